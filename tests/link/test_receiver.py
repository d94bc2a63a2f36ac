import math

import numpy as np
import pytest

from telerehab.errors import ConfigError
from telerehab.link.codec import encode
from telerehab.link.messages import CommandMsg, FeedbackMsg, RejectReason
from telerehab.link.receiver import LinkReceiver, LinkStats, ReceiverConfig

from .conftest import SESSION_ID, WALL_T0_NS, make_command, make_feedback


def command_receiver(**config: object) -> LinkReceiver[CommandMsg]:
    return LinkReceiver.for_commands(ReceiverConfig(SESSION_ID, **config))  # type: ignore[arg-type]


def feed(receiver: LinkReceiver[CommandMsg], seqs: list[int]) -> list[int]:
    accepted = []
    for seq in seqs:
        msg = receiver.receive(encode(make_command(seq, sender_wall_time_ns=WALL_T0_NS)))
        if msg is not None:
            accepted.append(msg.seq)
    return accepted


def assert_consistent(stats: LinkStats) -> None:
    assert stats.received == stats.accepted + stats.rejected_total
    assert set(stats.rejected) == set(RejectReason)


def test_in_order_stream_is_accepted() -> None:
    receiver = command_receiver()
    assert feed(receiver, list(range(10))) == list(range(10))
    stats = receiver.stats()
    assert (stats.received, stats.accepted, stats.dropped, stats.out_of_order) == (10, 10, 0, 0)
    assert stats.rejected_total == 0
    assert receiver.last_accepted_seq == 9
    assert receiver.last_error is None
    assert_consistent(stats)


def test_first_message_may_carry_any_seq() -> None:
    receiver = command_receiver()
    assert feed(receiver, [1000, 1001]) == [1000, 1001]
    assert receiver.stats().dropped == 0


def test_gaps_are_counted_as_dropped() -> None:
    receiver = command_receiver()
    assert feed(receiver, [0, 1, 5, 6, 10]) == [0, 1, 5, 6, 10]
    assert receiver.stats().dropped == 3 + 3


def test_duplicate_is_rejected_as_replayed_not_out_of_order() -> None:
    receiver = command_receiver()
    assert feed(receiver, [0, 1, 1, 0]) == [0, 1]
    stats = receiver.stats()
    assert stats.rejected[RejectReason.STALE_OR_REPLAYED] == 2
    assert stats.out_of_order == 0
    error = receiver.last_error
    assert error is not None and error.reason is RejectReason.STALE_OR_REPLAYED
    assert (error.field, error.value) == ("seq", 0)
    assert "> 1" in error.allowed
    assert_consistent(stats)


def test_out_of_order_arrival_is_counted_then_rejected_and_its_replay_is_not() -> None:
    receiver = command_receiver()
    assert feed(receiver, [0, 2, 1, 1, 3]) == [0, 2, 3]
    stats = receiver.stats()
    assert stats.out_of_order == 1
    assert stats.dropped == 1  # seq 1 never reached the controller
    assert stats.rejected[RejectReason.STALE_OR_REPLAYED] == 2
    assert_consistent(stats)


def test_older_than_the_replay_window_is_stale_without_counting_out_of_order() -> None:
    receiver = command_receiver(replay_window=4)
    assert feed(receiver, [0, 10, 3, 8, 8]) == [0, 10]
    stats = receiver.stats()
    assert stats.out_of_order == 1  # only 8 (offset 2 < 4); 3 is too old to tell
    assert stats.rejected[RejectReason.STALE_OR_REPLAYED] == 3


def test_huge_seq_jump_keeps_memory_bounded() -> None:
    receiver = command_receiver(replay_window=64)
    assert feed(receiver, [0, 2**62, 2**62 + 1]) == [0, 2**62, 2**62 + 1]
    assert receiver.stats().dropped == 2**62 - 1
    assert feed(receiver, [2**62 - 5]) == []
    assert receiver.stats().out_of_order == 1


def test_wrong_session_is_rejected_with_evidence() -> None:
    receiver = command_receiver()
    assert receiver.receive(encode(make_command(0, session_id="other"))) is None
    error = receiver.last_error
    assert error is not None
    assert (error.reason, error.field, error.value) == (RejectReason.WRONG_SESSION, "sid", "other")
    assert receiver.last_accepted_seq is None  # a foreign message does not move the window
    assert feed(receiver, [0]) == [0]


def test_codec_rejections_are_counted_and_never_raise() -> None:
    receiver = command_receiver()
    payloads = [b"", b"\xc1", encode(make_feedback(0)), encode(make_command(0))[:-3], b"\x90"]
    for payload in payloads:
        assert receiver.receive(payload) is None
    stats = receiver.stats()
    assert stats.rejected[RejectReason.UNDECODABLE] == 4
    assert stats.rejected[RejectReason.WRONG_TYPE] == 1
    assert stats.accepted == 0
    assert_consistent(stats)


def test_stats_snapshot_is_immutable_and_independent() -> None:
    receiver = command_receiver()
    receiver.receive(b"junk")
    snapshot = receiver.stats()
    with pytest.raises(TypeError):
        snapshot.rejected[RejectReason.UNDECODABLE] = 0  # type: ignore[index]
    receiver.receive(b"junk")
    assert snapshot.rejected[RejectReason.UNDECODABLE] == 1
    assert receiver.stats().rejected[RejectReason.UNDECODABLE] == 2


def test_wall_clock_delay_statistics() -> None:
    receiver = command_receiver(deadline_s=0.05)
    delays_ms = np.array([1.0, 2.0, 3.0, 4.0, 60.0, 10.0, 0.5])
    for seq, delay_ms in enumerate(delays_ms):
        sent_ns = WALL_T0_NS + seq * 1_000_000
        receiver.receive(
            encode(make_command(seq)), wall_time_ns=sent_ns + int(round(delay_ms * 1e6))
        )
    stats = receiver.stats()
    assert stats.late == 1
    delay = stats.wall_delay
    assert delay.samples == delays_ms.size
    np.testing.assert_allclose(
        [delay.mean_ms, delay.p50_ms, delay.p99_ms, delay.max_ms],
        [delays_ms.mean(), np.median(delays_ms), np.percentile(delays_ms, 99), 60.0],
        rtol=0.0,
        atol=1e-9,
    )
    assert stats.tick_delay.samples == 0 and math.isnan(stats.tick_delay.mean_ms)


def test_lockstep_tick_delay_statistics() -> None:
    receiver = command_receiver(tick_period_s=0.001, deadline_s=0.0045)
    for seq in range(20):
        delay_ticks = 3 if seq < 19 else 5
        receiver.receive(encode(make_command(seq)), tick=seq + delay_ticks)
    stats = receiver.stats()
    assert stats.late == 1
    np.testing.assert_allclose(stats.tick_delay.p50_ms, 3.0, rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(stats.tick_delay.max_ms, 5.0, rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(stats.tick_delay.mean_ms, (19 * 3 + 5) / 20, rtol=0, atol=1e-12)


def test_delay_ring_buffer_keeps_only_the_window() -> None:
    receiver = command_receiver(delay_window=8)
    for seq in range(100):
        receiver.receive(encode(make_command(seq)), tick=seq + seq % 10)
    stats = receiver.stats()
    assert stats.tick_delay.samples == 8
    last = np.array([seq % 10 for seq in range(92, 100)], dtype=float)
    np.testing.assert_allclose(stats.tick_delay.mean_ms, last.mean(), rtol=0.0, atol=1e-12)


def test_rejected_messages_do_not_count_in_delays() -> None:
    receiver = command_receiver()
    receiver.receive(encode(make_command(5)), tick=6)
    receiver.receive(encode(make_command(5)), tick=600)  # replay
    assert receiver.stats().tick_delay.samples == 1


def test_feedback_receiver() -> None:
    receiver: LinkReceiver[FeedbackMsg] = LinkReceiver.for_feedback(ReceiverConfig(SESSION_ID))
    msg = receiver.receive(encode(make_feedback(2)))
    assert msg is not None and msg.force_n == -12.5
    assert receiver.receive(encode(make_command(3))) is None
    assert receiver.stats().rejected[RejectReason.WRONG_TYPE] == 1


@pytest.mark.parametrize(
    ("overrides", "field"),
    [
        ({"session_id": "a/b"}, "session_id"),
        ({"tick_period_s": 0.0}, "tick_period_s"),
        ({"tick_period_s": math.nan}, "tick_period_s"),
        ({"deadline_s": -1.0}, "deadline_s"),
        ({"delay_window": 0}, "delay_window"),
        ({"delay_window": True}, "delay_window"),
        ({"replay_window": 2.0}, "replay_window"),
    ],
)
def test_receiver_config_validation(overrides: dict[str, object], field: str) -> None:
    fields: dict[str, object] = {"session_id": SESSION_ID, **overrides}
    with pytest.raises(ConfigError, match=field):
        ReceiverConfig(**fields)  # type: ignore[arg-type]


def test_every_reject_reason_has_a_crafted_input() -> None:
    import msgpack

    def wire(**overrides: object) -> bytes:
        obj = msgpack.unpackb(encode(make_command(50, sender_wall_time_ns=WALL_T0_NS)))
        obj.update(overrides)
        packed: bytes = msgpack.packb(obj)
        return packed

    crafted = {
        RejectReason.UNDECODABLE: b"\xc1",
        RejectReason.WRONG_VERSION: wire(v=99),
        RejectReason.WRONG_TYPE: encode(make_feedback(50)),
        RejectReason.BAD_FIELD: wire(x_m=True),
        RejectReason.NOT_FINITE: wire(v_m_s=math.inf),
        RejectReason.OUT_OF_RANGE: wire(x_m=-2.5),
        RejectReason.WRONG_SESSION: wire(sid="intruder"),
        RejectReason.STALE_OR_REPLAYED: wire(seq=49),
        RejectReason.FOREIGN_STREAM: wire(ep=999, seq=51),
    }
    assert set(crafted) == set(RejectReason)
    receiver = command_receiver()
    assert receiver.receive(wire(), now_s=0.0) is not None  # seq 50 accepted first
    for reason, payload in crafted.items():
        assert receiver.receive(payload, now_s=0.001) is None
        assert receiver.last_error is not None and receiver.last_error.reason is reason
    stats = receiver.stats()
    assert all(stats.rejected[reason] == 1 for reason in RejectReason)
    assert_consistent(stats)


def test_a_second_sender_is_refused_while_the_first_is_alive() -> None:
    receiver = command_receiver()
    assert receiver.receive(encode(make_command(10, epoch=1)), now_s=0.0) is not None
    intruder = encode(make_command(11, epoch=2))
    assert receiver.receive(intruder, now_s=0.049) is None
    assert receiver.last_error is not None
    assert receiver.last_error.reason is RejectReason.FOREIGN_STREAM
    assert receiver.receive(encode(make_command(11, epoch=1)), now_s=0.049) is not None
    assert receiver.stats().stream_restarts == 0


def test_a_restarted_sender_is_taken_over_after_silence_and_the_old_epoch_retired() -> None:
    receiver = command_receiver()
    assert receiver.receive(encode(make_command(500, epoch=1)), now_s=1.0) is not None
    # The new process counts seq from 0 again.
    assert receiver.receive(encode(make_command(0, epoch=2)), now_s=1.05) is not None
    assert receiver.last_accepted_seq == 0
    assert receiver.receive(encode(make_command(1, epoch=2)), now_s=1.051) is not None
    # A replay of the dead stream, even with a higher seq, is refused.
    assert receiver.receive(encode(make_command(501, epoch=1)), now_s=2.0) is None
    assert receiver.last_error is not None
    assert receiver.last_error.reason is RejectReason.STALE_OR_REPLAYED
    stats = receiver.stats()
    assert stats.stream_restarts == 1
    assert stats.accepted == 3
    assert_consistent(stats)


def test_takeover_uses_the_lockstep_clock_when_a_tick_is_given() -> None:
    receiver = command_receiver()
    assert receiver.receive(encode(make_command(5, epoch=1, sender_tick=5)), tick=6) is not None
    assert receiver.receive(encode(make_command(0, epoch=2, sender_tick=7)), tick=8) is None
    assert receiver.receive(encode(make_command(0, epoch=2, sender_tick=60)), tick=57) is not None
