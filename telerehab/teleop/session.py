"""Assembling a session: seeded streams, operator, impairments, ports; both sides in one process."""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Final, Literal

import numpy as np

from telerehab.config.link import LinkConfig
from telerehab.config.master import MasterConfig
from telerehab.config.slave import SlaveConfig
from telerehab.errors import ConfigError
from telerehab.humans.contact import KeepPushing
from telerehab.humans.operator import Operator
from telerehab.humans.reference import random_reference
from telerehab.humans.replay import ReplayOperator, load_recording
from telerehab.humans.therapist import SimulatedTherapist, sample_participant, sample_trial
from telerehab.link.endpoint import LinkEndpoint, Role
from telerehab.link.impairment import Impairment
from telerehab.link.lockstep import LockstepLink
from telerehab.link.transport import InMemoryHub, InMemoryTransport, Transport
from telerehab.teleop.master_side import MasterSide
from telerehab.teleop.ports import LinkPort, LockstepPort, RealtimePort
from telerehab.teleop.slave_side import SlaveSide
from telerehab.timing.clock import ClockMode, TimingStats, make_clock

Stream = Literal["participant", "trial", "motor_noise", "reference", "cmd_link", "fb_link"]
_STREAM_IDS: Final[dict[Stream, int]] = {
    "participant": 1,
    "reference": 2,
    "trial": 3,
    "motor_noise": 4,
    "cmd_link": 101,
    "fb_link": 102,
}


def stream_rng(seed: int, stream: Stream, *extra: int) -> np.random.Generator:
    """The generator of one named random stream of a session.

    Each stream depends only on the seed, its name and ``extra`` (e.g. participant and trial
    numbers), so a side in another process draws exactly what it would draw in this one.

    Args:
        seed: the session seed (>= 0).
        stream: which stream.
        *extra: further non-negative integers that select a sub-stream.

    Returns:
        A fresh generator.
    """
    return np.random.default_rng([seed, _STREAM_IDS[stream], *extra])


def build_therapist(
    cfg: MasterConfig, *, participant: int = 0, trial: int = 0
) -> SimulatedTherapist:
    """The simulated therapist of a session: participant and trial drawn from the seed.

    Args:
        cfg: the master configuration (seed, population, timestep).
        participant: participant number (its parameters and its reference trajectory).
        trial: trial number (the trial-to-trial variation and the motor noise).

    Returns:
        The therapist.
    """
    seed = cfg.seed
    person = sample_participant(stream_rng(seed, "participant", participant), cfg.therapist)
    params = sample_trial(person, stream_rng(seed, "trial", participant, trial))
    reference = random_reference(
        stream_rng(seed, "reference", participant), cfg.therapist.reference
    )
    noise = stream_rng(seed, "motor_noise", participant, trial)
    return SimulatedTherapist(params, reference, noise, cfg.timestep_s)


def build_operator(cfg: MasterConfig, *, participant: int = 0, trial: int = 0) -> Operator:
    """The operator the config asks for (simulated therapist or replay).

    Raises:
        ConfigError, DatasetError: the replay file is missing or malformed.
    """
    if cfg.operator == "replay":
        recording = load_recording(cfg.replay.path, cfg.replay.kind)
        return ReplayOperator(recording, cfg.replay)
    therapist = build_therapist(cfg, participant=participant, trial=trial)
    if cfg.push_after_reference_n > 0.0:
        return KeepPushing(therapist, push_n=cfg.push_after_reference_n)
    return therapist


def make_port(
    transport: Transport,
    link: LinkConfig,
    role: Role,
    clock: ClockMode,
    period_s: float,
    seed: int,
) -> LinkPort:
    """The link port of one side on ``transport``.

    Args:
        transport: in-memory or Zenoh.
        link: the side's link config (session, its outgoing impairment).
        role: ``"master"`` or ``"slave"``.
        clock: ``"realtime"`` (a :class:`LinkEndpoint`) or ``"lockstep"`` (a
            :class:`LockstepLink`).
        period_s: the loop period [s].
        seed: the session seed (the impairment's stream).

    Returns:
        The port.
    """
    rng = stream_rng(seed, "cmd_link" if role == "master" else "fb_link")
    if clock == "lockstep":
        impairment = Impairment(link.impairment, rng, tick_period_s=period_s)
        return LockstepPort(
            LockstepLink(
                transport,
                link.session_id,
                role,
                impairment,
                period_s=period_s,
                peer_timeout_s=link.lockstep_peer_timeout_s,
            )
        )
    impairment = Impairment(link.impairment, rng)
    return RealtimePort(LinkEndpoint(transport, link.session_id, role, impairment))


@dataclass(frozen=True, slots=True)
class PairResult:
    """Both sides of a one-process session after the run.

    Attributes:
        master: the master side (signals in ``master.table``).
        slave: the slave side (signals in ``slave.table``).
        timing: the shared clock's figures.
        ticks: ticks run.
    """

    master: MasterSide
    slave: SlaveSide
    timing: TimingStats
    ticks: int


def run_pair(
    master_cfg: MasterConfig,
    slave_cfg: SlaveConfig,
    operator: Operator,
    duration_s: float,
    clock_mode: ClockMode,
    *,
    stop: threading.Event | None = None,
    on_tick: Callable[[int, MasterSide, SlaveSide], None] | None = None,
) -> PairResult:
    """Run master and slave in one process over an in-memory link, on one clock.

    Each tick the master steps first, then the slave. In lockstep this gives exactly what two
    processes over Zenoh give for the same seeds (the link delivers by tick either way).

    Args:
        master_cfg: the master's config (its impairment is the command direction).
        slave_cfg: the slave's config (its impairment is the feedback direction).
        operator: who holds the master handle.
        duration_s: simulated duration [s].
        clock_mode: ``"lockstep"`` or ``"realtime"``.
        stop: set it to end early.
        on_tick: called after both sides stepped, with the tick and the sides (e.g. to record
            the rows they just appended); it runs on the loop's time.

    Returns:
        Both sides and the timing.

    Raises:
        ConfigError: the two sides' periods or sessions differ.
    """
    period_s = slave_cfg.sim.timestep_s
    if master_cfg.timestep_s != period_s:
        raise ConfigError(
            f"master timestep_s = {master_cfg.timestep_s} differs from the slave's "
            f"sim.timestep_s = {period_s}; both sides must tick at the same rate"
        )
    if master_cfg.link.session_id != slave_cfg.link.session_id:
        raise ConfigError(
            f"master link.session_id = {master_cfg.link.session_id!r} differs from the "
            f"slave's {slave_cfg.link.session_id!r}"
        )
    n_ticks = round(duration_s / period_s)
    realtime = clock_mode == "realtime"
    slave = SlaveSide(slave_cfg, realtime=realtime, capacity_ticks=n_ticks)
    master = MasterSide(master_cfg, operator, realtime=realtime, capacity_ticks=n_ticks)
    hub = InMemoryHub()
    with InMemoryTransport(hub) as t_master, InMemoryTransport(hub) as t_slave:
        m_port = make_port(
            t_master, master_cfg.link, "master", clock_mode, period_s, master_cfg.seed
        )
        s_port = make_port(t_slave, slave_cfg.link, "slave", clock_mode, period_s, slave_cfg.seed)
        clock = make_clock(clock_mode, period_s, slave_cfg.clock.on_time_tolerance_s)
        done = 0
        try:
            for tick in range(n_ticks):
                if stop is not None and stop.is_set():
                    break
                now_s = clock.wait(tick)
                m_port.send(master.step(tick, now_s, m_port.begin(tick, now_s)), tick, now_s)
                m_port.end(tick, now_s)
                s_port.send(slave.step(tick, now_s, s_port.begin(tick, now_s)), tick, now_s)
                s_port.end(tick, now_s)
                if on_tick is not None:
                    on_tick(tick, master, slave)
                # The next tick's input-independent work, as run_loop does it (after the
                # callback: it leaves the simulation half-way into its next step).
                slave.prepare()
                done += 1
        finally:
            m_port.close()
            s_port.close()
    return PairResult(master=master, slave=slave, timing=clock.stats(), ticks=done)
