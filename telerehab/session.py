"""Both sides in one process: master and slave over an in-memory link, on one clock."""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass

from telerehab.config.master import MasterConfig
from telerehab.config.slave import SlaveConfig
from telerehab.errors import ConfigError
from telerehab.link.ports import make_port
from telerehab.link.transport import InMemoryHub, InMemoryTransport
from telerehab.robot.side import SlaveSide
from telerehab.teleoperator.operators.base import Operator
from telerehab.teleoperator.side import MasterSide
from telerehab.timing.clock import ClockMode, TimingStats, make_clock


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
