import dataclasses
from collections import Counter
from collections.abc import Callable
from typing import Any

import msgpack
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from telerehab.errors import ConfigError
from telerehab.link.codec import decode_command, decode_feedback, encode
from telerehab.link.messages import (
    FORCE_LIMIT_N,
    INT_FIELD_MAX,
    MAX_MESSAGE_BYTES,
    POSITION_LIMIT_M,
    VELOCITY_LIMIT_M_S,
    CommandMsg,
    FeedbackMsg,
    MessageRejectedError,
    RejectReason,
)
from telerehab.link.receiver import LinkReceiver, ReceiverConfig
from tests.link.malformed import (
    RECEIVER_KINDS,
    MalformedKind,
    MalformedMessage,
    expected_counts,
    generate_malformed,
)

from .conftest import SESSION_ID, make_command, make_feedback

SEEDS = (0, 1, 2, 3, 20240611)
N_MALFORMED = 2000
N_VALID = 1000
PERIOD_S = 1e-3
"""Receive-time step of the simulated live stream: far below takeover_silence_s."""

COMMAND_FLOATS = ("t_s", "x_m", "v_m_s", "e_in_j", "e_out_j")
FEEDBACK_FLOATS = ("t_s", "f_n", "x_m", "v_m_s", "drawer_m", "e_in_j", "e_out_j")
INTS = ("seq", "tick", "wall_ns", "ep")
COMMAND_KEYS = ("type", "v", "sid", *INTS, *COMMAND_FLOATS, "flags")
FEEDBACK_KEYS = ("type", "v", "sid", *INTS, *FEEDBACK_FLOATS, "flags")


@dataclasses.dataclass(frozen=True)
class Side:
    """One attacked key: its message factory, receiver and decoder."""

    name: str
    make: Callable[..., CommandMsg | FeedbackMsg]
    receiver: Callable[[ReceiverConfig], LinkReceiver[Any]]
    decode: Callable[[bytes], CommandMsg | FeedbackMsg]
    keys: tuple[str, ...]
    floats: tuple[str, ...]


COMMAND_SIDE = Side(
    "cmd", make_command, LinkReceiver.for_commands, decode_command, COMMAND_KEYS, COMMAND_FLOATS
)
FEEDBACK_SIDE = Side(
    "fb", make_feedback, LinkReceiver.for_feedback, decode_feedback, FEEDBACK_KEYS, FEEDBACK_FLOATS
)
SIDES = pytest.mark.parametrize("side", [COMMAND_SIDE, FEEDBACK_SIDE], ids=lambda side: side.name)


def make_template(side: Side, rng: np.random.Generator) -> CommandMsg | FeedbackMsg:
    """A message of a live stream that has been running for a while, with a random epoch."""
    return side.make(int(rng.integers(10_000, 10**12)), epoch=int(rng.integers(1, 2**62)))


def describe(message: MalformedMessage, outcome: object) -> str:
    return f"{message.kind.name} {message.payload[:60]!r}... -> {outcome}"


def outcome_of(receiver: LinkReceiver[Any], message: MalformedMessage, now_s: float) -> str | None:
    """None if the receiver rejected the message as labelled, else what went wrong."""
    result = receiver.receive(message.payload, now_s=now_s)
    if result is not None:
        return describe(message, f"ACCEPTED {result}")
    error = receiver.last_error
    assert error is not None
    if error.reason is not message.expected:
        return describe(message, f"{error.reason.name}, expected {message.expected.name}: {error}")
    if message.field is not None and error.field != message.field:
        return describe(message, f"field {error.field!r}, expected {message.field!r}: {error}")
    return None


# -- the flood: malformed messages interleaved with a live stream ---------------------------


@SIDES
@pytest.mark.parametrize("seed", SEEDS)
def test_flood_is_rejected_exactly_as_labelled_while_the_live_stream_is_accepted(
    side: Side, seed: int
) -> None:
    rng = np.random.default_rng(seed)
    template = make_template(side, rng)
    receiver = side.receiver(ReceiverConfig(SESSION_ID))
    now_s = 10.0
    assert receiver.receive(encode(template), now_s=now_s) == template  # the template is live
    malformed = generate_malformed(N_MALFORMED, rng, session_id=SESSION_ID, template=template)
    assert len(malformed) == N_MALFORMED
    assert {message.kind for message in malformed} == set(MalformedKind)

    schedule = rng.permutation(np.r_[np.zeros(N_MALFORMED, dtype=bool), np.ones(N_VALID, bool)])
    pending = iter(malformed)
    failures: list[str] = []
    sent = 0
    for is_valid in schedule:
        if is_valid:
            sent += 1
            now_s += PERIOD_S
            valid = template._replace(seq=template.seq + sent)
            assert receiver.receive(encode(valid), now_s=now_s) == valid
        else:  # between two valid messages: the live sender is never silent
            failure = outcome_of(receiver, next(pending), now_s + 0.5 * PERIOD_S)
            if failure is not None:
                failures.append(failure)
    assert failures == []

    stats = receiver.stats()
    assert dict(stats.rejected) == expected_counts(malformed)
    assert stats.accepted == N_VALID + 1
    assert stats.received == N_VALID + 1 + N_MALFORMED
    assert (stats.dropped, stats.stream_restarts) == (0, 0)
    assert receiver.last_accepted_seq == template.seq + N_VALID


@SIDES
@pytest.mark.parametrize("seed", SEEDS[:2])
def test_codec_kinds_fail_in_the_decoder_and_receiver_kinds_are_well_formed(
    side: Side, seed: int
) -> None:
    rng = np.random.default_rng(seed)
    template = make_template(side, rng)
    for message in generate_malformed(N_MALFORMED, rng, session_id=SESSION_ID, template=template):
        if message.kind in RECEIVER_KINDS:
            decoded = side.decode(message.payload)
            assert isinstance(decoded, type(template))
            continue
        with pytest.raises(MessageRejectedError) as info:
            side.decode(message.payload)
        assert info.value.reason is message.expected, describe(message, info.value)
        if message.field is not None:
            assert info.value.field == message.field, describe(message, info.value)


@SIDES
def test_every_field_is_hit_by_the_per_field_kinds(side: Side) -> None:
    template = side.make(50_000, epoch=77)
    messages = generate_malformed(
        N_MALFORMED, np.random.default_rng(5), session_id=SESSION_ID, template=template
    )
    fields: dict[MalformedKind, set[str | None]] = {kind: set() for kind in MalformedKind}
    for message in messages:
        fields[message.kind].add(message.field)
    numbers = set(side.keys) - {"type", "v", "sid", "flags"}
    assert fields[MalformedKind.MISSING_KEY] == set(side.keys)
    assert fields[MalformedKind.WRONG_FIELD_TYPE] == set(side.keys)
    assert fields[MalformedKind.NESTED_MAP] == set(side.keys)
    assert fields[MalformedKind.NOT_FINITE] == set(side.floats)
    assert fields[MalformedKind.OUT_OF_RANGE] == numbers
    assert fields[MalformedKind.UNKNOWN_FLAG_BITS] == {"flags"}
    assert fields[MalformedKind.FOREIGN_STREAM] == {"ep"}
    oversized = [m for m in messages if m.kind is MalformedKind.OVERSIZED]
    assert min(len(m.payload) for m in oversized) == MAX_MESSAGE_BYTES + 1
    others = [m for m in messages if m.kind is not MalformedKind.OVERSIZED]
    assert max(len(m.payload) for m in others) <= MAX_MESSAGE_BYTES


# -- the generator's contract ---------------------------------------------------------------


def test_kinds_are_balanced_and_limited_to_the_requested_ones() -> None:
    kinds = [MalformedKind.NOT_FINITE, MalformedKind.REPLAYED, MalformedKind.GARBAGE]
    messages = generate_malformed(
        301, np.random.default_rng(1), session_id=SESSION_ID, template=make_command(9), kinds=kinds
    )
    counts = Counter(message.kind for message in messages)
    assert set(counts) == set(kinds)
    assert sorted(counts.values()) == [100, 100, 101]
    assert all(message.expected is message.kind.expected for message in messages)
    counts_by_reason = expected_counts(messages)
    assert set(counts_by_reason) == set(RejectReason)
    assert counts_by_reason[RejectReason.NOT_FINITE] == counts[MalformedKind.NOT_FINITE]
    assert counts_by_reason[RejectReason.UNDECODABLE] == counts[MalformedKind.GARBAGE]
    assert counts_by_reason[RejectReason.WRONG_SESSION] == 0


def test_fewer_messages_than_kinds_are_all_of_distinct_kinds() -> None:
    messages = generate_malformed(
        5, np.random.default_rng(3), session_id=SESSION_ID, template=make_command(9)
    )
    assert len({message.kind for message in messages}) == 5
    assert (
        generate_malformed(
            0, np.random.default_rng(3), session_id=SESSION_ID, template=make_command(9)
        )
        == []
    )


def test_output_depends_only_on_the_generator_state() -> None:
    def payloads(seed: int) -> list[bytes]:
        messages = generate_malformed(
            200, np.random.default_rng(seed), session_id=SESSION_ID, template=make_feedback(9)
        )
        return [message.payload for message in messages]

    assert payloads(4) == payloads(4)
    assert payloads(4) != payloads(5)


def test_replayed_is_the_template_byte_for_byte() -> None:
    template = make_command(321, epoch=8)
    messages = generate_malformed(
        10,
        np.random.default_rng(0),
        session_id=SESSION_ID,
        template=template,
        kinds=[MalformedKind.REPLAYED],
    )
    assert {message.payload for message in messages} == {encode(template)}


@pytest.mark.parametrize(
    ("overrides", "field"),
    [
        ({"n": -1}, "n"),
        ({"n": True}, "n"),
        ({"n": 2.0}, "n"),
        ({"rng": 5}, "rng"),
        ({"kinds": []}, "kinds"),
        ({"kinds": ["garbage"]}, "kinds"),
        ({"session_id": "other"}, "session_id"),
        ({"session_id": "a/b"}, "session_id"),
        ({"template": make_command(1, position_m=3.0)}, "template"),
        ({"template": make_command(1, schema_version=2)}, "template"),
        ({"template": "cmd"}, "template"),
    ],
)
def test_bad_arguments_are_config_errors_naming_the_argument(
    overrides: dict[str, Any], field: str
) -> None:
    arguments: dict[str, Any] = {
        "n": 10,
        "rng": np.random.default_rng(0),
        "session_id": SESSION_ID,
        "template": make_command(1),
        **overrides,
    }
    n, rng = arguments.pop("n"), arguments.pop("rng")
    with pytest.raises(ConfigError, match=field):
        generate_malformed(n, rng, **arguments)


# -- where the receiver-state expectations stop being certain (documented conditions) --------


def test_foreign_stream_is_only_certain_while_the_live_sender_is_alive() -> None:
    template = make_command(100, epoch=5)
    receiver = LinkReceiver.for_commands(ReceiverConfig(SESSION_ID, takeover_silence_s=0.05))
    assert receiver.receive(encode(template), now_s=1.0) is not None
    foreign = generate_malformed(
        2,
        np.random.default_rng(0),
        session_id=SESSION_ID,
        template=template,
        kinds=[MalformedKind.FOREIGN_STREAM],
    )
    assert receiver.receive(foreign[0].payload, now_s=1.049) is None
    assert receiver.last_error is not None
    assert receiver.last_error.reason is RejectReason.FOREIGN_STREAM
    # After takeover_silence_s without a valid message, a new epoch is taken over by design.
    assert receiver.receive(foreign[1].payload, now_s=1.05) is not None
    assert receiver.stats().stream_restarts == 1


def test_stale_kinds_need_the_template_to_have_been_accepted() -> None:
    template = make_command(100, epoch=5)
    stale = generate_malformed(
        1,
        np.random.default_rng(0),
        session_id=SESSION_ID,
        template=template,
        kinds=[MalformedKind.STALE_SEQ],
    )[0]
    fresh_receiver = LinkReceiver.for_commands(ReceiverConfig(SESSION_ID))
    assert fresh_receiver.receive(stale.payload, now_s=0.0) is not None  # first message: any seq


# -- templates at the edges of the ranges -----------------------------------------------------

FUZZ = settings(
    deadline=None,
    database=None,
    derandomize=True,
    max_examples=60,
    suppress_health_check=[HealthCheck.too_slow],
)
edge_counters = st.sampled_from([0, 1, INT_FIELD_MAX - 1, INT_FIELD_MAX]) | st.integers(
    0, INT_FIELD_MAX
)
session_ids = st.sampled_from([SESSION_ID, "a", "Z", "x" * 64, "-", "_0"]) | st.text(
    alphabet="abcXYZ019_-", min_size=1, max_size=64
)


@FUZZ
@given(
    as_command=st.booleans(),
    session_id=session_ids,
    seq=edge_counters,
    epoch=edge_counters,
    position_m=st.sampled_from([-POSITION_LIMIT_M, 0.0, POSITION_LIMIT_M]),
    velocity_m_s=st.sampled_from([-VELOCITY_LIMIT_M_S, VELOCITY_LIMIT_M_S]),
    seed=st.integers(0, 2**32 - 1),
)
def test_expectations_hold_for_templates_at_the_edges(
    as_command: bool,
    session_id: str,
    seq: int,
    epoch: int,
    position_m: float,
    velocity_m_s: float,
    seed: int,
) -> None:
    side = COMMAND_SIDE if as_command else FEEDBACK_SIDE
    extra: dict[str, object] = {} if as_command else {"force_n": FORCE_LIMIT_N}
    template = side.make(
        seq,
        session_id=session_id,
        epoch=epoch,
        sender_tick=INT_FIELD_MAX,
        sender_wall_time_ns=0,
        position_m=position_m,
        velocity_m_s=velocity_m_s,
        **extra,
    )
    receiver = side.receiver(ReceiverConfig(session_id))
    assert receiver.receive(encode(template), now_s=0.0) is not None
    messages = generate_malformed(
        2 * len(MalformedKind),
        np.random.default_rng(seed),
        session_id=session_id,
        template=template,
    )
    failures = [outcome_of(receiver, message, 0.0) for message in messages]
    assert [failure for failure in failures if failure is not None] == []
    assert dict(receiver.stats().rejected) == expected_counts(messages)


# The property "decode_command / decode_feedback raise nothing but MessageRejectedError on
# arbitrary bytes and msgpack objects" is already tested in test_codec.py
# (test_arbitrary_bytes_raise_only_message_errors, test_arbitrary_maps_raise_only_message_errors,
# test_one_corrupted_field_is_rejected_or_valid); it is not repeated here.

# -- codec behaviour that disagrees with its documentation (reported, not fixed) ---------------


def valid_command_wire() -> dict[str, Any]:
    wire: dict[str, Any] = msgpack.unpackb(encode(make_command(3)))
    return wire


def rejection(data: bytes) -> RejectReason | None:
    try:
        decode_command(data)
    except MessageRejectedError as error:
        return error.reason
    return None



def test_a_bin_key_is_undecodable() -> None:
    # RejectReason.UNDECODABLE: "Not one msgpack map with string keys".
    wire: dict[str | bytes, Any] = {key: value for key, value in valid_command_wire().items()}
    wire[b"x"] = 1
    data = msgpack.packb(wire, use_bin_type=True)
    assert rejection(data) is RejectReason.UNDECODABLE



def test_a_duplicate_key_is_rejected() -> None:
    wire = valid_command_wire()
    body = b"".join(msgpack.packb(key) + msgpack.packb(value) for key, value in wire.items())
    duplicate = msgpack.packb("seq") + msgpack.packb(10**6)
    data = bytes((0x80 | (len(wire) + 1),)) + body + duplicate  # 14 entries, 13 distinct keys
    assert rejection(data) is not None



def test_a_zero_length_extension_value_is_undecodable_like_any_extension() -> None:
    def with_ext(data: bytes) -> bytes:
        packed: bytes = msgpack.packb({**valid_command_wire(), "x_m": msgpack.ExtType(5, data)})
        return packed

    assert rejection(with_ext(b"a")) is RejectReason.UNDECODABLE
    assert rejection(with_ext(b"")) is RejectReason.UNDECODABLE
