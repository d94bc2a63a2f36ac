"""What a fault did to the slave, read from its recorded signals: gaps, holds, peaks, recovery.

Numpy in, numbers out, no I/O. ``signals`` is a side's table as saved (``slave.npz``) or as
recorded (an episode): one float64 array of shape (rows,) per column of
:data:`~telerehab.robot.side.SLAVE_COLUMNS`, one row per tick.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Final

import numpy as np
from numpy.typing import NDArray

F64 = NDArray[np.float64]
Signals = Mapping[str, F64]

FULL_OPENING_M: Final = 0.24
"""A demonstration has finished when the drawer is open this far [m] (travel 0.25 m)."""
MOVED_M: Final = 0.005
"""The drawer moved again after a fault if it opened this much further [m]."""
JUMP_SLACK: Final = 1.01
"""A re-engagement has no jump if the reference moves at most this × the speed limit × dt per
tick, and its speed changes at most this × the acceleration limit × dt per tick."""
_JUMP_BEFORE_TICKS: Final = 5
_JUMP_AFTER_TICKS: Final = 50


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
        """Whether the watchdog had to hold the slave in this gap.

        The slave compares the age of its last command with the timeout on float deadlines, so
        it holds 50 or 51 ticks after the last command (for a 50 ms timeout at 1 kHz); a gap
        the next command ends at tick 51 may therefore pass without a hold. A hold is needed
        when the gap is longer than that: engaged and gap > timeout + 1.5 ticks.
        """
        return self.engaged and self.gap_s > watchdog_timeout_s + 1.5 * dt_s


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
    return int(np.count_nonzero(~(age >= limits.watchdog_timeout_s - 0.5 * limits.dt_s)))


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

        Whether the demonstration then also finished (:attr:`finished`) is reported beside it:
        where the slave re-anchors the master's position (a new stream, or
        ``tmkt_resume_speed_m_s = 0``), the motion made while it held is not given back, and
        the master's handle may reach its workspace stop before the drawer is fully open.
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
    worst: float | None = None
    for k, last in enumerate(rises.tolist()):
        end = int(rises[k + 1]) if k + 1 < rises.size else t.size - 1
        if t[end] - t[last] <= watchdog_timeout_s + 0.5 * dt_s:
            continue
        down = np.flatnonzero(up[last + 1 : end + 1] == 0.0)
        took = float(t[last + 1 + int(down[0])] - t[last]) if down.size else math.inf
        worst = took if worst is None else max(worst, took)
    return worst
