import array
import math
from typing import Any

import msgpack
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from telerehab.errors import MessageError
from telerehab.link.codec import decode, decode_command, decode_feedback, encode
from telerehab.link.messages import (
    ENERGY_MAX_J,
    FORCE_LIMIT_N,
    INT_FIELD_MAX,
    MAX_MESSAGE_BYTES,
    POSITION_LIMIT_M,
    SCHEMA_VERSION,
    VELOCITY_LIMIT_M_S,
    CommandFlags,
    CommandMsg,
    FeedbackFlags,
    FeedbackMsg,
    MessageRejectedError,
    RejectReason,
)

from .conftest import make_command, make_feedback

COMMAND_KEYS = (
    "type",
    "v",
    "sid",
    "seq",
    "tick",
    "t_s",
    "wall_ns",
    "ep",
    "x_m",
    "v_m_s",
    "e_in_j",
    "e_out_j",
    "flags",
)
FEEDBACK_KEYS = (
    "type",
    "v",
    "sid",
    "seq",
    "tick",
    "t_s",
    "wall_ns",
    "ep",
    "f_n",
    "x_m",
    "v_m_s",
    "drawer_m",
    "e_in_j",
    "e_out_j",
    "flags",
)
ALL_KEYS = tuple(sorted(set(COMMAND_KEYS) | set(FEEDBACK_KEYS)))
FUZZ = settings(
    deadline=None, database=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow]
)


def command_wire(**overrides: object) -> dict[str, Any]:
    wire: dict[str, Any] = msgpack.unpackb(encode(make_command(3)))
    wire.update(overrides)
    return wire


def feedback_wire(**overrides: object) -> dict[str, Any]:
    wire: dict[str, Any] = msgpack.unpackb(encode(make_feedback(3)))
    wire.update(overrides)
    return wire


def pack(obj: object) -> bytes:
    packed: bytes = msgpack.packb(obj, use_bin_type=True)
    return packed


def reject(data: object, decoder: Any = decode_command) -> MessageRejectedError:
    with pytest.raises(MessageRejectedError) as info:
        decoder(data)
    return info.value


# -- round trip -----------------------------------------------------------------------------


def test_wire_keys_are_the_documented_ones() -> None:
    assert tuple(msgpack.unpackb(encode(make_command()))) == COMMAND_KEYS
    assert tuple(msgpack.unpackb(encode(make_feedback()))) == FEEDBACK_KEYS
    wire = msgpack.unpackb(encode(make_feedback()))
    assert wire["type"] == "fb" and wire["v"] == SCHEMA_VERSION


def test_round_trip_of_both_messages() -> None:
    command = make_command(7)
    feedback = make_feedback(9, flags=int(FeedbackFlags.SAFE_HOLD | FeedbackFlags.RECORDING))
    assert decode_command(encode(command)) == command
    assert decode_feedback(encode(feedback)) == feedback
    assert decode(encode(command)) == command
    assert decode(encode(feedback)) == feedback
    assert len(encode(feedback)) < 200


def test_intflag_and_numpy_scalars_are_encoded_as_plain_numbers() -> None:
    command = make_command(
        sender_tick=np.int64(4),
        flags=CommandFlags.ENABLE | CommandFlags.HOLD,
        position_m=np.float32(0.5),
        velocity_m_s=np.float64(-1.25),
    )
    decoded = decode_command(encode(command))
    assert type(decoded.sender_tick) is int and decoded.sender_tick == 4
    assert type(decoded.flags) is int and decoded.flags == 5
    assert CommandFlags.HOLD in CommandFlags(decoded.flags)
    assert type(decoded.position_m) is float
    np.testing.assert_allclose(decoded.position_m, 0.5, rtol=0.0, atol=0.0)


def test_plain_and_converted_fields_encode_to_the_same_bytes() -> None:
    # Plain ints and floats take encode's fast path, numpy scalars and IntFlags the converting
    # one: both must write the same wire bytes.
    command = make_command(5)
    converted_command = command._replace(
        seq=np.int64(command.seq),
        position_m=np.float64(command.position_m),
        flags=CommandFlags(command.flags),
    )
    assert encode(converted_command) == encode(command)
    feedback = make_feedback(6)
    converted_feedback = feedback._replace(
        sender_tick=np.uint32(feedback.sender_tick), force_n=np.float64(feedback.force_n)
    )
    assert encode(converted_feedback) == encode(feedback)


def test_integers_are_accepted_for_float_fields() -> None:
    decoded = decode_command(pack(command_wire(x_m=1, t_s=0, e_in_j=12)))
    assert type(decoded.position_m) is float and decoded.position_m == 1.0
    assert type(decoded.sender_time_s) is float and decoded.sender_time_s == 0.0


def test_limits_themselves_are_accepted() -> None:
    command = make_command(
        seq=INT_FIELD_MAX,
        sender_tick=INT_FIELD_MAX,
        sender_wall_time_ns=INT_FIELD_MAX,
        position_m=-POSITION_LIMIT_M,
        velocity_m_s=VELOCITY_LIMIT_M_S,
        energy_in_j=ENERGY_MAX_J,
        energy_out_j=0.0,
        flags=7,
    )
    assert decode_command(encode(command)) == command
    feedback = make_feedback(force_n=-FORCE_LIMIT_N, drawer_position_m=POSITION_LIMIT_M, flags=15)
    assert decode_feedback(encode(feedback)) == feedback


session_ids = st.text(
    alphabet="abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_-",
    min_size=1,
    max_size=64,
)
counters = st.integers(min_value=0, max_value=INT_FIELD_MAX)
times = st.floats(min_value=0.0, allow_nan=False, allow_infinity=False)
energies = st.floats(min_value=0.0, allow_nan=False, allow_infinity=False)


def bounded(limit: float) -> st.SearchStrategy[float]:
    return st.floats(min_value=-limit, max_value=limit, allow_nan=False)


commands = st.builds(
    CommandMsg,
    st.just(SCHEMA_VERSION),
    session_ids,
    counters,
    counters,
    times,
    counters,
    bounded(POSITION_LIMIT_M),
    bounded(VELOCITY_LIMIT_M_S),
    energies,
    energies,
    st.integers(min_value=0, max_value=7),
    st.integers(min_value=0, max_value=2**63 - 1),
)
feedbacks = st.builds(
    FeedbackMsg,
    st.just(SCHEMA_VERSION),
    session_ids,
    counters,
    counters,
    times,
    counters,
    bounded(FORCE_LIMIT_N),
    bounded(POSITION_LIMIT_M),
    bounded(VELOCITY_LIMIT_M_S),
    bounded(POSITION_LIMIT_M),
    energies,
    energies,
    st.integers(min_value=0, max_value=15),
    st.integers(min_value=0, max_value=2**63 - 1),
)


@settings(FUZZ, max_examples=300)
@given(commands)
def test_valid_commands_round_trip(command: CommandMsg) -> None:
    assert decode_command(encode(command)) == command


@settings(FUZZ, max_examples=300)
@given(feedbacks)
def test_valid_feedback_round_trips(feedback: FeedbackMsg) -> None:
    assert decode_feedback(encode(feedback)) == feedback


# -- nothing but MessageError on arbitrary input --------------------------------------------


def assert_decoders_only_raise_message_errors(data: object) -> None:
    for decoder in (decode_command, decode_feedback, decode):
        try:
            decoder(data)  # type: ignore[arg-type]
        except MessageRejectedError as error:
            assert isinstance(error, MessageError)
            assert isinstance(error.reason, RejectReason)


@settings(FUZZ, max_examples=700)
@given(st.binary(max_size=256))
def test_arbitrary_bytes_raise_only_message_errors(data: bytes) -> None:
    assert_decoders_only_raise_message_errors(data)


junk_scalars = (
    st.none()
    | st.booleans()
    | st.integers(min_value=-(2**63), max_value=2**64 - 1)
    | st.floats()
    | st.text(max_size=20)
    | st.binary(max_size=20)
)
junk = st.recursive(
    junk_scalars,
    lambda inner: (
        st.lists(inner, max_size=4)
        | st.dictionaries(st.text(max_size=8) | st.integers(-(2**63), 2**64 - 1), inner, max_size=4)
    ),
    max_leaves=6,
)


@settings(FUZZ, max_examples=300)
@given(st.dictionaries(st.sampled_from(ALL_KEYS) | st.text(max_size=4), junk, max_size=14))
def test_arbitrary_maps_raise_only_message_errors(obj: dict[Any, Any]) -> None:
    assert_decoders_only_raise_message_errors(pack(obj))


@settings(FUZZ, max_examples=600)
@given(st.sampled_from(FEEDBACK_KEYS), junk, st.booleans())
def test_one_corrupted_field_is_rejected_or_valid(key: str, value: object, as_cmd: bool) -> None:
    wire = command_wire() if as_cmd and key in COMMAND_KEYS else feedback_wire()
    wire[key] = value
    data = pack(wire)
    assert_decoders_only_raise_message_errors(data)
    try:
        msg = decode(data)
    except MessageRejectedError as error:
        assert error.field == key or error.reason is RejectReason.UNDECODABLE
    else:  # the junk happened to be valid: it must come back unchanged (1 == 1.0)
        assert msgpack.unpackb(encode(msg)) == wire


@pytest.mark.parametrize(
    "data",
    [
        "text",
        None,
        5,
        1.5,
        ["\x80"],
        object(),
        memoryview(array.array("d", [1.0, 2.0])),  # multi-byte items
        memoryview(bytes(2000)),
    ],
)
def test_non_bytes_input_is_undecodable(data: object) -> None:
    assert reject(data).reason is RejectReason.UNDECODABLE


def test_bytearray_and_memoryview_are_accepted() -> None:
    data = encode(make_command(1))
    assert decode_command(bytearray(data)) == make_command(1)
    assert decode_command(memoryview(data)) == make_command(1)


# -- every reject reason from a crafted input -----------------------------------------------


@pytest.mark.parametrize(
    "data",
    [
        b"",
        b"\xc1",  # never used in msgpack
        encode(make_command())[:-1],  # truncated
        encode(make_command()) + b"\x00",  # trailing bytes
        pack([1, 2, 3]),  # not a map
        pack(7),
        b"\x81\x01\x02",  # {1: 2}: non-string key
        b"\x81\x91\x01\x02",  # {[1]: 2}
        b"\xc7\x01\x05a",  # extension type
        b"\xd6\xff\x00\x00\x00\x01",  # msgpack timestamp extension
        b"\x81\xa1v\xa2\xff\xfe",  # invalid UTF-8 in a string
        b"\xdf\xff\xff\xff\xff",  # map header claiming 2**32-1 entries
        b"\x91" * 5000,  # deep nesting, too long
        b"\x91" * 1000 + b"\xc0",  # deep nesting within the length limit
        pack(command_wire(sid="x" * (MAX_MESSAGE_BYTES + 1))),  # longer than allowed
    ],
)
def test_undecodable(data: bytes) -> None:
    error = reject(data)
    assert error.reason is RejectReason.UNDECODABLE
    assert "UNDECODABLE" in str(error)


def test_wrong_version() -> None:
    error = reject(pack(command_wire(v=2)))
    assert (error.reason, error.field, error.value, error.allowed) == (
        RejectReason.WRONG_VERSION,
        "v",
        2,
        "1",
    )
    # A newer version is reported as such even if its fields changed.
    assert reject(pack({"type": "cmd", "v": 2, "new": 1})).reason is RejectReason.WRONG_VERSION


def test_wrong_type() -> None:
    error = reject(encode(make_feedback()), decode_command)
    assert (error.reason, error.field, error.value) == (RejectReason.WRONG_TYPE, "type", "fb")
    assert reject(encode(make_command()), decode_feedback).reason is RejectReason.WRONG_TYPE
    error = reject(pack(command_wire(type="xyz")), decode)
    assert (error.reason, error.value) == (RejectReason.WRONG_TYPE, "xyz")
    assert reject(b"not-a-message", decode).reason is RejectReason.UNDECODABLE


@pytest.mark.parametrize(
    ("overrides", "field"),
    [
        ({"x_m": True}, "x_m"),  # bools are not numbers
        ({"seq": False}, "seq"),
        ({"flags": True}, "flags"),
        ({"seq": 1.0}, "seq"),  # floats are not ints
        ({"wall_ns": "1"}, "wall_ns"),
        ({"v_m_s": [0.1]}, "v_m_s"),  # wrong shape
        ({"e_in_j": {"a": 1}}, "e_in_j"),  # nested junk
        ({"t_s": None}, "t_s"),
        ({"x_m": b"\x00" * 8}, "x_m"),
        ({"sid": ""}, "sid"),
        ({"sid": "a/b"}, "sid"),
        ({"sid": 5}, "sid"),
        ({"sid": "x" * 65}, "sid"),
        ({"v": "1"}, "v"),
        ({"v": True}, "v"),
        ({"type": 1}, "type"),
        ({"extra": 1}, "'extra'"),
    ],
)
def test_bad_field(overrides: dict[str, object], field: str) -> None:
    error = reject(pack(command_wire(**overrides)))
    assert error.reason is RejectReason.BAD_FIELD
    assert error.field == field
    assert field in str(error) and "allowed" in str(error)


@pytest.mark.parametrize("key", COMMAND_KEYS)
def test_missing_key_is_a_bad_field(key: str) -> None:
    wire = command_wire()
    del wire[key]
    error = reject(pack(wire))
    assert error.reason is RejectReason.BAD_FIELD
    assert error.field == key


def test_feedback_keys_are_not_allowed_in_a_command() -> None:
    error = reject(pack(command_wire(f_n=1.0)))
    assert (error.reason, error.field) == (RejectReason.BAD_FIELD, "'f_n'")
    assert "extra" in str(error)


@pytest.mark.parametrize("key", ["t_s", "x_m", "v_m_s", "e_in_j", "e_out_j"])
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_not_finite_command(key: str, value: float) -> None:
    error = reject(pack(command_wire(**{key: value})))
    assert (error.reason, error.field) == (RejectReason.NOT_FINITE, key)


@pytest.mark.parametrize("key", ["f_n", "drawer_m"])
def test_not_finite_feedback(key: str) -> None:
    error = reject(pack(feedback_wire(**{key: math.nan})), decode_feedback)
    assert (error.reason, error.field) == (RejectReason.NOT_FINITE, key)


@pytest.mark.parametrize(
    ("overrides", "field"),
    [
        ({"x_m": 2.0000001}, "x_m"),
        ({"x_m": -3}, "x_m"),
        ({"v_m_s": 5.5}, "v_m_s"),
        ({"e_in_j": -1e-12}, "e_in_j"),
        ({"t_s": -0.001}, "t_s"),
        ({"seq": -1}, "seq"),
        ({"seq": 2**63}, "seq"),
        ({"tick": 2**64 - 1}, "tick"),  # huge ints
        ({"x_m": 2**64 - 1}, "x_m"),
        ({"wall_ns": -(2**63)}, "wall_ns"),
        ({"flags": 8}, "flags"),  # unknown bit
        ({"flags": -1}, "flags"),
    ],
)
def test_out_of_range(overrides: dict[str, object], field: str) -> None:
    error = reject(pack(command_wire(**overrides)))
    assert (error.reason, error.field) == (RejectReason.OUT_OF_RANGE, field)
    assert error.value == next(iter(overrides.values()))
    assert error.allowed


def test_out_of_range_feedback_force_and_flags() -> None:
    error = reject(pack(feedback_wire(f_n=1000.5)), decode_feedback)
    assert (error.reason, error.field, error.value) == (RejectReason.OUT_OF_RANGE, "f_n", 1000.5)
    assert "1000.0" in error.allowed
    error = reject(pack(feedback_wire(flags=16)), decode_feedback)
    assert (error.reason, error.field) == (RejectReason.OUT_OF_RANGE, "flags")


def test_first_bad_field_in_table_order_is_reported() -> None:
    error = reject(pack(command_wire(seq=-1, x_m=math.nan, flags=99)))
    assert error.field == "seq"


def test_evidence_is_truncated_in_the_message() -> None:
    error = reject(pack(command_wire(sid="é" * 300)))
    assert error.value == "é" * 300
    assert len(str(error)) < 300


# -- encode validates -----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("overrides", "reason"),
    [
        ({"position_m": 2.5}, RejectReason.OUT_OF_RANGE),
        ({"velocity_m_s": math.nan}, RejectReason.NOT_FINITE),
        ({"position_m": True}, RejectReason.BAD_FIELD),
        ({"seq": 1.5}, RejectReason.BAD_FIELD),
        ({"seq": -1}, RejectReason.OUT_OF_RANGE),
        ({"energy_in_j": 10**400}, RejectReason.OUT_OF_RANGE),
        ({"session_id": "bad id"}, RejectReason.BAD_FIELD),
        ({"schema_version": 2}, RejectReason.WRONG_VERSION),
        ({"flags": 64}, RejectReason.OUT_OF_RANGE),
    ],
)
def test_encode_refuses_what_a_receiver_would_reject(
    overrides: dict[str, object], reason: RejectReason
) -> None:
    with pytest.raises(MessageRejectedError) as info:
        encode(make_command(**overrides))  # type: ignore[arg-type]
    assert info.value.reason is reason


def test_encode_refuses_other_objects() -> None:
    with pytest.raises(MessageRejectedError) as info:
        encode("hello")  # type: ignore[arg-type]
    assert info.value.reason is RejectReason.WRONG_TYPE
