"""The verdict on one fault, read from what the slave recorded: gaps, holds, peaks, recovery.

The analysis is numpy in, numbers out, no I/O. ``signals`` is a side's table as saved
(``slave.npz``) or as recorded (an episode): one float64 array of shape (rows,) per column of
:data:`~telerehab.robot.columns.SLAVE_COLUMNS`, one row per tick. :class:`Verdict` turns the
figures of a fault (with the dataset check's outcome) into its report row.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

from telerehab.config.slave import SlaveConfig
from telerehab.experiments.faults.dataset_check import DataOutcome
from telerehab.experiments.faults.plan import FULL_OPENING_M, SETTLE_S, FaultName, FaultsConfig

F64 = NDArray[np.float64]
Signals = Mapping[str, F64]
MOVED_M: Final = 0.005
"""The drawer moved again after a fault if it opened this much further [m]."""
JUMP_SLACK: Final = 1.01
"""A re-engagement has no jump if the reference moves at most this × the speed limit × dt per
tick, and its speed changes at most this × the acceleration limit × dt per tick."""
_JUMP_BEFORE_TICKS: Final = 5
_JUMP_AFTER_TICKS: Final = 50


@dataclass(frozen=True, slots=True)
class WatchdogMargins:
    """The lines the judging draws around the watchdog timeout (from :func:`watchdog_margins`).

    Attributes:
        hold_needed_gap_s: a command gap longer than this must hold the slave [s].
        expired_age_s: a hold after a command at least this old is the watchdog's [s].
        master_gap_s: a feedback gap longer than this must show the link down at the master [s].
    """

    hold_needed_gap_s: float
    expired_age_s: float
    master_gap_s: float


def watchdog_margins(watchdog_timeout_s: float, dt_s: float) -> WatchdogMargins:
    """The margins for a watchdog timeout and a tick period, each in ticks of ``dt_s``.

    On float deadlines the slave holds N or N + 1 ticks after its last command for a timeout
    of N ticks; the margins are half a tick clear of those.
    """
    return WatchdogMargins(
        # +1.5 ticks: past the last tick the watchdog may fire on (N + 1).
        hold_needed_gap_s=watchdog_timeout_s + 1.5 * dt_s,
        # -0.5 tick: the watchdog's own float deadline, met up to half a tick early.
        expired_age_s=watchdog_timeout_s - 0.5 * dt_s,
        # +0.5 tick: the first tick past the master's own timeout.
        master_gap_s=watchdog_timeout_s + 0.5 * dt_s,
    )


def watchdog_timeout_s(slave: SlaveConfig) -> float:
    """The slave's watchdog timeout [s]: the one place this experiment reads it."""
    return slave.safety.watchdog_timeout_s


@dataclass(frozen=True, slots=True)
class Limits:
    """What the slave must stay within, and its watchdog.

    Attributes:
        watchdog_timeout_s: no command for this long must hold the slave [s].
        dt_s: the control period [s].
        max_force_n: the slave's force limit [N].
        max_speed_m_s: the slave's speed limit [m/s].
        max_accel_m_s2: the slave's acceleration limit [m/s²].
        margin_ticks: ticks a hold may come after the timeout and still pass.
    """

    watchdog_timeout_s: float
    dt_s: float
    max_force_n: float
    max_speed_m_s: float
    max_accel_m_s2: float
    margin_ticks: int = 2

    @property
    def hold_deadline_s(self) -> float:
        """The latest a hold may come after the last command [s]: timeout + margin."""
        return self.watchdog_timeout_s + self.margin_ticks * self.dt_s


@dataclass(frozen=True, slots=True)
class CommandGap:
    """A stretch of ticks without a new command at the slave.

    Attributes:
        last_index: row of the last command before the gap.
        next_index: row of the next command, None if none came before the signals end.
        start_s: sim time of ``last_index`` [s].
        gap_s: time from the last command to the next one (or to the end) [s].
        engaged: whether the slave followed the master at ``last_index``.
        hold_index: first row in safe hold after ``last_index`` (before ``next_index``), or None.
        time_to_hold_s: sim time from the last command to the hold [s], or None.
        time_to_hold_wall_s: the same on the measured wall clock of those ticks [s], or None.
    """

    last_index: int
    next_index: int | None
    start_s: float
    gap_s: float
    engaged: bool
    hold_index: int | None
    time_to_hold_s: float | None
    time_to_hold_wall_s: float | None

    def hold_needed(self, watchdog_timeout_s: float, dt_s: float) -> bool:
        """Whether the watchdog had to hold the slave in this gap (engaged, and long enough).

        See :attr:`WatchdogMargins.hold_needed_gap_s`.
        """
        margins = watchdog_margins(watchdog_timeout_s, dt_s)
        return self.engaged and self.gap_s > margins.hold_needed_gap_s


def arrivals(signals: Signals) -> NDArray[np.int64]:
    """Rows at which the slave accepted at least one new command.

    The first row counts if it already has accepted commands (an episode begins engaged).
    """
    accepted = signals["accepted"]
    if accepted.size == 0:
        return np.zeros(0, dtype=np.int64)
    rises = np.flatnonzero(np.diff(accepted) > 0) + 1
    if accepted[0] > 0:
        rises = np.concatenate([[0], rises])
    return rises.astype(np.int64)


def command_gaps(signals: Signals, min_gap_s: float) -> list[CommandGap]:
    """Every gap of at least ``min_gap_s`` between commands, including the one at the end.

    Args:
        signals: the slave's signals (``time_s``, ``wall_time_s``, ``accepted``, ``hold``).
        min_gap_s: shortest gap reported [s].

    Returns:
        The gaps in time order.
    """
    t = signals["time_s"]
    wall = signals["wall_time_s"]
    hold = signals["hold"]
    rows = t.size
    rises = arrivals(signals)
    gaps: list[CommandGap] = []
    for k, last in enumerate(rises.tolist()):
        nxt: int | None = int(rises[k + 1]) if k + 1 < rises.size else None
        end = nxt if nxt is not None else rows - 1
        gap_s = float(t[end] - t[last])
        if gap_s < min_gap_s:
            continue
        stop = nxt if nxt is not None else rows
        held = np.flatnonzero(hold[last + 1 : stop] == 1.0)
        hold_index = last + 1 + int(held[0]) if held.size else None
        gaps.append(
            CommandGap(
                last_index=last,
                next_index=nxt,
                start_s=float(t[last]),
                gap_s=gap_s,
                engaged=bool(hold[last] == 0.0),
                hold_index=hold_index,
                time_to_hold_s=None if hold_index is None else float(t[hold_index] - t[last]),
                time_to_hold_wall_s=None
                if hold_index is None
                else float(wall[hold_index] - wall[last]),
            )
        )
    return gaps


def hold_starts(signals: Signals) -> NDArray[np.int64]:
    """Rows at which the slave entered safe hold (``hold`` went 0 → 1)."""
    hold = signals["hold"]
    return (np.flatnonzero((hold[1:] == 1.0) & (hold[:-1] == 0.0)) + 1).astype(np.int64)


def engagements(signals: Signals) -> NDArray[np.int64]:
    """Rows at which the slave (re-)engaged a master (``hold`` went 1 → 0, or row 0 engaged)."""
    hold = signals["hold"]
    if hold.size == 0:
        return np.zeros(0, dtype=np.int64)
    rows = np.flatnonzero((hold[1:] == 0.0) & (hold[:-1] == 1.0)) + 1
    if hold[0] == 0.0:
        rows = np.concatenate([[0], rows])
    return rows.astype(np.int64)


def unexplained_holds(signals: Signals, limits: Limits) -> int:
    """Holds entered while the last command was younger than the watchdog timeout.

    The slave holds on its watchdog (no command for the timeout) or when the master asks; the
    masters of these runs never ask, so any other hold means the watchdog misfired (e.g. it
    read a clock that jumped).
    """
    starts = hold_starts(signals)
    if starts.size == 0:
        return 0
    age = signals["cmd_age_s"][starts]
    expired_s = watchdog_margins(limits.watchdog_timeout_s, limits.dt_s).expired_age_s
    return int(np.count_nonzero(~(age >= expired_s)))


def rows_between(signals: Signals, t0_s: float, t1_s: float) -> slice:
    """The rows with ``t0_s <= time_s <= t1_s`` (sim time is increasing)."""
    t = signals["time_s"]
    return slice(int(np.searchsorted(t, t0_s, "left")), int(np.searchsorted(t, t1_s, "right")))


def peaks(signals: Signals, rows: slice) -> tuple[float, float]:
    """Peak |interaction force| [N] and peak |end-effector speed| along the axis [m/s]."""
    force = np.abs(signals["force_n"][rows])
    speed = np.abs(signals["sd_m_s"][rows])
    return (
        float(force.max()) if force.size else 0.0,
        float(speed.max()) if speed.size else 0.0,
    )


def reference_steps(signals: Signals, row: int) -> tuple[float, float]:
    """Largest per-tick change of the reference position [m] and speed [m/s] around ``row``."""
    lo = max(row - _JUMP_BEFORE_TICKS, 0)
    hi = min(row + _JUMP_AFTER_TICKS, signals["s_ref_m"].size)
    if hi - lo < 2:
        return 0.0, 0.0
    dx = np.abs(np.diff(signals["s_ref_m"][lo:hi]))
    dv = np.abs(np.diff(signals["sd_ref_m_s"][lo:hi]))
    return float(dx.max()), float(dv.max())


@dataclass(frozen=True, slots=True)
class Recovery:
    """How the session went on after a fault.

    Attributes:
        commands_resumed: the slave accepted commands again after the fault.
        engaged_at_s: sim time of the (re-)engagement that followed [s], None if none.
        no_jump: the reference moved and accelerated within the limits around it.
        max_ref_step_m: the largest per-tick reference step around it [m].
        max_ref_speed_step_m_s: the largest per-tick reference speed step around it [m/s].
        drawer_at_engage_m: the drawer opening then [m].
        drawer_max_after_m: the largest opening after it [m].
        moving: the drawer opened at least :data:`MOVED_M` further (or was already open).
        finished: the drawer reached :data:`FULL_OPENING_M` after it.
    """

    commands_resumed: bool
    engaged_at_s: float | None
    no_jump: bool
    max_ref_step_m: float
    max_ref_speed_step_m_s: float
    drawer_at_engage_m: float
    drawer_max_after_m: float
    moving: bool
    finished: bool

    @property
    def recovered(self) -> bool:
        """The session went on: commands back, hold released without a jump, drawer moving.

        Not whether it finished (:attr:`finished`, reported beside it; see docs/faults.md).
        """
        return (
            self.commands_resumed
            and self.engaged_at_s is not None
            and self.no_jump
            and self.moving
        )


def recovery_after(signals: Signals, row: int, limits: Limits) -> Recovery:
    """How the session went on from ``row`` (the end of a fault) to the end of the signals.

    The engagement examined is the first row from ``row`` on where the slave follows a master.
    If the slave was engaged at ``row`` already (a fault that needed no hold), that row is it.
    """
    hold = signals["hold"]
    drawer = signals["drawer_m"]
    rises = arrivals(signals)
    commands_resumed = bool(np.any(rises >= row))
    engaged = np.flatnonzero(hold[row:] == 0.0)
    if not engaged.size:
        return Recovery(commands_resumed, None, False, 0.0, 0.0, float("nan"), float("nan"),
                        False, False)
    at = row + int(engaged[0])
    step_m, step_m_s = reference_steps(signals, at)
    no_jump = (
        step_m <= JUMP_SLACK * limits.max_speed_m_s * limits.dt_s
        and step_m_s <= JUMP_SLACK * limits.max_accel_m_s2 * limits.dt_s
    )
    start_m = float(drawer[at])
    best_m = float(drawer[at:].max())
    return Recovery(
        commands_resumed=commands_resumed,
        engaged_at_s=float(signals["time_s"][at]),
        no_jump=no_jump,
        max_ref_step_m=step_m,
        max_ref_speed_step_m_s=step_m_s,
        drawer_at_engage_m=start_m,
        drawer_max_after_m=best_m,
        moving=best_m - start_m >= MOVED_M or start_m >= FULL_OPENING_M,
        finished=best_m >= FULL_OPENING_M,
    )


def master_link_down_s(master: Signals, watchdog_timeout_s: float, dt_s: float) -> float | None:
    """The longest time the master took to show the link down in a feedback gap [s].

    Over every gap in the master's accepted feedback longer than the timeout (after its first
    feedback): time from the last feedback to the first tick with ``link_up`` 0, from which on
    it renders no force (inf if it never did). None if there was no such gap.
    """
    accepted = master["accepted"]
    t = master["tick"] * dt_s
    up = master["link_up"]
    rises = np.flatnonzero(np.diff(accepted) > 0) + 1
    gap_s = watchdog_margins(watchdog_timeout_s, dt_s).master_gap_s
    worst: float | None = None
    for k, last in enumerate(rises.tolist()):
        end = int(rises[k + 1]) if k + 1 < rises.size else t.size - 1
        if t[end] - t[last] <= gap_s:
            continue
        down = np.flatnonzero(up[last + 1 : end + 1] == 0.0)
        took = float(t[last + 1 + int(down[0])] - t[last]) if down.size else math.inf
        worst = took if worst is None else max(worst, took)
    return worst


# -- the verdict ------------------------------------------------------------------------------


def limits_for(cfg: FaultsConfig) -> Limits:
    """What the slave of every fault's session must stay within (its defaults)."""
    slave = SlaveConfig()
    return Limits(
        watchdog_timeout_s=watchdog_timeout_s(slave),
        dt_s=slave.sim.timestep_s,
        max_force_n=slave.safety.max_force_n,
        max_speed_m_s=slave.safety.max_speed_m_s,
        max_accel_m_s2=slave.safety.max_accel_m_s2,
        margin_ticks=cfg.hold_margin_ticks,
    )


def ms(value_s: float | None) -> float | None:
    """Seconds as milliseconds rounded to the µs, None kept."""
    return None if value_s is None else round(1e3 * value_s, 3)


def gap_json(gap: CommandGap, limits: Limits) -> dict[str, Any]:
    """A gap as a report event: when, how long, whether it needed a hold and got one."""
    return {
        "at_s": round(gap.start_s, 3),
        "gap_ms": ms(gap.gap_s),
        "hold_needed": gap.hold_needed(limits.watchdog_timeout_s, limits.dt_s),
        "time_to_hold_ms": ms(gap.time_to_hold_s),
        "time_to_hold_wall_ms": ms(gap.time_to_hold_wall_s),
    }


@dataclass
class Verdict:
    """The figures of one fault, before they become a report row."""

    fault: FaultName
    injected: str
    hold_needed: bool
    hold_why: str
    needed_gaps: list[CommandGap]
    window_peaks: tuple[float, float]
    session_peaks: tuple[float, float]
    recovery: Recovery | None
    unexplained_holds: int
    data: DataOutcome
    events: list[dict[str, Any]] = field(default_factory=list)
    extra: dict[str, Any] = field(default_factory=dict)

    def row(self, limits: Limits, wall_s: float, logged: dict[str, int]) -> dict[str, Any]:
        """The fault's report row: the figures, what failed and whether it passed."""
        failures: list[str] = []
        if self.hold_needed and not self.needed_gaps:
            failures.append("the fault needs a hold but no gap beyond the watchdog was seen")
        times = [g.time_to_hold_s for g in self.needed_gaps]
        if any(t is None for t in times):
            failures.append("a gap beyond the watchdog timeout did not hold the slave")
        measured = [t for t in times if t is not None]
        worst = max(measured) if measured else None
        if worst is not None and worst > limits.hold_deadline_s + 1e-9:
            failures.append(
                f"hold after {1e3 * worst:.1f} ms > {1e3 * limits.hold_deadline_s:.0f} ms"
            )
        walls = [g.time_to_hold_wall_s for g in self.needed_gaps if g.time_to_hold_wall_s]
        force_n, speed_m_s = self.session_peaks
        if not force_n < limits.max_force_n:
            failures.append(f"force {force_n:.1f} N >= {limits.max_force_n} N")
        if not speed_m_s < limits.max_speed_m_s:
            failures.append(f"speed {speed_m_s:.3f} m/s >= {limits.max_speed_m_s} m/s")
        recovered = self.recovery is not None and self.recovery.recovered
        if not recovered:
            failures.append("the session did not recover")
        if self.unexplained_holds:
            failures.append(f"{self.unexplained_holds} holds with a live command stream")
        if self.data.lost:
            failures.append(f"{self.data.lost} finished episodes lost or corrupted")
        if self.data.problems:
            failures.append("dataset problems: " + "; ".join(self.data.problems))
        rec = self.recovery
        return {
            "fault": self.fault,
            "injected": self.injected,
            "hold_needed": self.hold_needed,
            "hold_why": self.hold_why,
            "holds_in_window": len(self.needed_gaps),
            "time_to_hold_ms": ms(worst),
            "time_to_hold_wall_ms": ms(max(walls)) if walls else None,
            "hold_deadline_ms": ms(limits.hold_deadline_s),
            "peak_force_n": round(self.window_peaks[0], 3),
            "peak_speed_m_s": round(self.window_peaks[1], 4),
            "session_peak_force_n": round(force_n, 3),
            "session_peak_speed_m_s": round(speed_m_s, 4),
            "recovered": recovered,
            "demonstration_finished": rec is not None and rec.finished,
            "recovery": None
            if rec is None
            else {
                "commands_resumed": rec.commands_resumed,
                "engaged_at_s": None if rec.engaged_at_s is None else round(rec.engaged_at_s, 3),
                "no_jump": rec.no_jump,
                "max_ref_step_mm": round(1e3 * rec.max_ref_step_m, 4),
                "max_ref_speed_step_mm_s": round(1e3 * rec.max_ref_speed_step_m_s, 3),
                "drawer_at_engage_mm": round(1e3 * rec.drawer_at_engage_m, 1),
                "drawer_max_after_mm": round(1e3 * rec.drawer_max_after_m, 1),
                "moving": rec.moving,
                "finished": rec.finished,
            },
            "unexplained_holds": self.unexplained_holds,
            "episodes_lost": self.data.lost,
            "episodes": self.data.episodes,
            "episodes_verified_against_signals": self.data.verified,
            "interrupted_episode": self.data.interrupted,
            "dataset_problems": self.data.problems,
            "events": self.events,
            "logged": logged,
            "wall_s": round(wall_s, 1),
            "passed": not failures,
            "failures": failures,
            **self.extra,
        }


def session_peaks(signal_sets: Sequence[Signals]) -> tuple[float, float]:
    """Peak |force| [N] and |speed| [m/s] over every row of every set."""
    force = speed = 0.0
    for signals in signal_sets:
        f, v = peaks(signals, slice(None))
        force, speed = max(force, f), max(speed, v)
    return force, speed


def judge_gaps(
    fault: FaultName,
    injected: str,
    slave: Signals,
    t0_s: float,
    t1_s: float | None,
    limits: Limits,
    data: DataOutcome,
    *,
    no_hold_why: str,
    hold_why: str,
    hold_needed: bool | None = None,
    only_first: bool = False,
) -> Verdict:
    """A fault seen as gaps in the slave's commands in ``[t0_s, t1_s]`` (None: to the end).

    Every gap beyond the watchdog that began while engaged must hold the slave in time, and
    the session must recover after the last of them (or, if none, from ``t0_s``).
    ``hold_needed``: whether the fault itself stops the commands beyond the timeout (None:
    whether any gap did). ``only_first``: the fault is the first such gap (a crash: later gaps
    are the run's end).
    """
    end_s = float(slave["time_s"][-1]) if t1_s is None else t1_s
    gaps = [g for g in command_gaps(slave, 0.005) if t0_s <= g.start_s <= end_s]
    needed = [g for g in gaps if g.hold_needed(limits.watchdog_timeout_s, limits.dt_s)]
    if only_first and needed:
        needed = needed[:1]
        gaps = [g for g in gaps if g.start_s <= needed[0].start_s]
        if needed[0].next_index is not None:
            end_s = float(slave["time_s"][needed[0].next_index])
    if needed and needed[-1].next_index is None:
        recovery = Recovery(False, None, False, 0.0, 0.0, math.nan, math.nan, False, False)
        window = rows_between(slave, t0_s, end_s)
    else:
        start_row = (
            needed[-1].next_index
            if needed and needed[-1].next_index is not None
            else rows_between(slave, t0_s, t0_s).start
        )
        recovery = recovery_after(slave, start_row, limits)
        settle_s = (recovery.engaged_at_s or t0_s) + SETTLE_S
        window = rows_between(slave, t0_s, max(end_s, settle_s))
    needs = bool(needed) if hold_needed is None else hold_needed
    return Verdict(
        fault=fault,
        injected=injected,
        hold_needed=needs,
        hold_why=hold_why if needs else no_hold_why,
        needed_gaps=needed,
        window_peaks=peaks(slave, window),
        session_peaks=session_peaks([slave]),
        recovery=recovery,
        unexplained_holds=unexplained_holds(slave, limits),
        data=data,
        events=[gap_json(g, limits) for g in gaps],
    )
