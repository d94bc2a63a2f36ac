import numpy as np
import pytest

from telerehab.errors import ConfigError
from telerehab.link.codec import encode
from telerehab.link.endpoint import LinkEndpoint
from telerehab.link.impairment import Impairment, ImpairmentConfig
from telerehab.link.keys import command_key, feedback_key
from telerehab.link.receiver import LinkReceiver, ReceiverConfig
from telerehab.link.transport import InMemoryHub, InMemoryTransport

from .conftest import SESSION_ID, make_command, make_feedback

TICK_S = 0.001


def make_pair(
    rng: np.random.Generator, forward: ImpairmentConfig, backward: ImpairmentConfig
) -> tuple[LinkEndpoint, LinkEndpoint]:
    hub = InMemoryHub()
    master_rng, slave_rng = rng.spawn(2)
    master = LinkEndpoint(
        InMemoryTransport(hub),
        SESSION_ID,
        "master",
        Impairment(forward, master_rng, tick_period_s=TICK_S),
    )
    slave = LinkEndpoint(
        InMemoryTransport(hub),
        SESSION_ID,
        "slave",
        Impairment(backward, slave_rng, tick_period_s=TICK_S),
    )
    return master, slave


def test_keys_follow_the_role(rng: np.random.Generator) -> None:
    master, slave = make_pair(rng, ImpairmentConfig(), ImpairmentConfig())
    assert (master.out_key, master.in_key) == (command_key(SESSION_ID), feedback_key(SESSION_ID))
    assert (slave.out_key, slave.in_key) == (feedback_key(SESSION_ID), command_key(SESSION_ID))


def test_lockstep_round_trip_takes_exactly_forward_plus_backward_ticks(
    rng: np.random.Generator,
) -> None:
    master, slave = make_pair(rng, ImpairmentConfig(delay_s=0.003), ImpairmentConfig(delay_s=0.002))
    slave_rx = LinkReceiver.for_commands(ReceiverConfig(SESSION_ID, tick_period_s=TICK_S))
    master_rx = LinkReceiver.for_feedback(ReceiverConfig(SESSION_ID, tick_period_s=TICK_S))
    command_arrivals: dict[int, int] = {}
    echo_arrivals: dict[int, int] = {}
    fb_seq = 0
    for tick in range(60):
        master.tick(tick)
        slave.tick(tick)
        for payload in slave.receive():
            command = slave_rx.receive(payload, tick=tick)
            assert command is not None
            command_arrivals[command.seq] = tick
            # The slave echoes the command's seq in its feedback's sender_tick field.
            slave.send(
                encode(
                    make_feedback(
                        fb_seq, sender_tick=tick, flags=0, sender_time_s=command.seq * 1.0
                    )
                ),
                tick,
            )
            fb_seq += 1
        for payload in master.receive():
            feedback = master_rx.receive(payload, tick=tick)
            assert feedback is not None
            echo_arrivals[int(feedback.sender_time_s)] = tick
        if tick < 40:
            master.send(encode(make_command(tick)), tick)
    assert command_arrivals == {k: k + 3 for k in range(40)}
    assert echo_arrivals == {k: k + 5 for k in range(40)}
    np.testing.assert_allclose(slave_rx.stats().tick_delay.max_ms, 3.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(master_rx.stats().tick_delay.p50_ms, 2.0, rtol=0, atol=1e-12)
    assert master.published == 40 and slave.published == 40


def test_losses_show_up_as_receiver_drops(rng: np.random.Generator) -> None:
    lossy = ImpairmentConfig(delay_s=0.002, loss="bernoulli", loss_prob=0.2)
    master, slave = make_pair(rng, lossy, ImpairmentConfig())
    receiver = LinkReceiver.for_commands(ReceiverConfig(SESSION_ID))
    sent_ok = []
    for tick in range(1010):
        master.tick(tick)
        for payload in slave.receive():
            receiver.receive(payload, tick=tick)
        if tick < 1000:
            sent_ok.append(master.send(encode(make_command(tick)), tick))
    last_delivered = max(k for k, ok in enumerate(sent_ok) if ok)
    first_delivered = min(k for k, ok in enumerate(sent_ok) if ok)
    lost_between = sum(1 for ok in sent_ok[first_delivered:last_delivered] if not ok)
    stats = receiver.stats()
    assert stats.accepted == sum(sent_ok) == master.impairment.pushed - master.impairment.lost
    assert stats.dropped == lost_between > 0


def test_invalid_role_is_refused(rng: np.random.Generator) -> None:
    impairment = Impairment(ImpairmentConfig(), rng, tick_period_s=TICK_S)
    with pytest.raises(ConfigError, match="role"):
        LinkEndpoint(
            InMemoryTransport(InMemoryHub()),
            SESSION_ID,
            "observer",  # type: ignore[arg-type]
            impairment,
        )
