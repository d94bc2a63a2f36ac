"""The fault analysis on synthetic signals: gaps, time to hold, unexplained holds, recovery."""

from __future__ import annotations

import numpy as np
import pytest

from telerehab.experiments.faults import verdict as fa

DT_S = 0.001
LIMITS = fa.Limits(
    watchdog_timeout_s=0.05, dt_s=DT_S, max_force_n=60.0, max_speed_m_s=0.3,
    max_accel_m_s2=3.0, margin_ticks=2,
)


def _signals(n: int = 3000) -> dict[str, np.ndarray]:
    """A slave engaged from row 0, one command per tick, the drawer opening at 0.1 m/s."""
    t = np.arange(n) * DT_S
    s_ref = 0.1 * t
    return {
        "time_s": t,
        "wall_time_s": 1.7e9 + t,
        "accepted": np.arange(1, n + 1, dtype=float),
        "hold": np.zeros(n),
        "cmd_age_s": np.zeros(n),
        "s_ref_m": s_ref,
        "sd_ref_m_s": np.full(n, 0.1),
        "sd_m_s": np.full(n, 0.1),
        "drawer_m": s_ref.copy(),
        "force_n": np.full(n, 5.0),
    }


def _gap(s: dict[str, np.ndarray], last: int, ticks: int, hold_after: int | None) -> None:
    """No command for ``ticks`` after row ``last``; hold ``hold_after`` ticks after it."""
    s["accepted"][last + 1 :] -= ticks - 1
    s["accepted"][last + 1 : last + ticks] = s["accepted"][last]
    s["cmd_age_s"][last + 1 : last + ticks] = np.arange(1, ticks) * DT_S
    if hold_after is not None:
        s["hold"][last + hold_after : last + ticks] = 1.0
        # Held: the reference stops; engaged again it moves on from there (no jump).
        frozen = s["s_ref_m"][last + hold_after]
        s["s_ref_m"][last + hold_after : last + ticks] = frozen
        if last + ticks < s["s_ref_m"].size:
            s["s_ref_m"][last + ticks :] -= s["s_ref_m"][last + ticks] - frozen


def test_a_long_gap_is_found_with_its_time_to_hold_and_a_short_one_needs_none() -> None:
    s = _signals()
    _gap(s, 999, 200, 50)
    _gap(s, 1999, 30, None)
    gaps = fa.command_gaps(s, 0.005)
    assert [g.last_index for g in gaps] == [999, 1999]
    long, short = gaps
    assert long.next_index == 1199 and long.gap_s == pytest.approx(0.2)
    assert long.hold_needed(LIMITS.watchdog_timeout_s, DT_S)
    assert long.time_to_hold_s == pytest.approx(0.05)
    assert long.time_to_hold_wall_s == pytest.approx(0.05, abs=1e-6)
    assert not short.hold_needed(LIMITS.watchdog_timeout_s, DT_S)
    assert short.hold_index is None
    assert fa.unexplained_holds(s, LIMITS) == 0
    assert LIMITS.hold_deadline_s == pytest.approx(0.052)


@pytest.mark.parametrize(("ticks", "needed"), [(50, False), (51, False), (52, True)])
def test_a_hold_is_needed_only_past_the_tick_the_watchdog_may_fire(
    ticks: int, needed: bool
) -> None:
    s = _signals()
    _gap(s, 999, ticks, None)
    (gap,) = fa.command_gaps(s, 0.005)
    assert gap.gap_s == pytest.approx(ticks * DT_S)
    assert gap.hold_needed(LIMITS.watchdog_timeout_s, DT_S) is needed


def test_a_hold_with_a_live_command_stream_is_unexplained() -> None:
    s = _signals()
    s["hold"][1500:1600] = 1.0  # held although commands kept coming (age 0)
    assert fa.unexplained_holds(s, LIMITS) == 1
    assert fa.hold_starts(s).tolist() == [1500]
    assert fa.engagements(s).tolist() == [0, 1600]


def test_recovery_sees_the_drawer_move_on_without_a_jump() -> None:
    s = _signals()
    _gap(s, 999, 200, 50)
    recovery = fa.recovery_after(s, 1199, LIMITS)
    assert recovery.commands_resumed and recovery.no_jump and recovery.moving
    assert recovery.engaged_at_s == pytest.approx(1.199)
    assert recovery.finished  # 300 mm by the end
    assert recovery.recovered
    short = _signals(2000)
    _gap(short, 999, 200, 50)
    recovery = fa.recovery_after(short, 1199, LIMITS)
    assert recovery.recovered and not recovery.finished  # 200 mm: going on, not done


def test_a_reference_jump_at_reengagement_is_caught() -> None:
    s = _signals()
    _gap(s, 999, 200, 50)
    s["s_ref_m"][1199:] += 0.01  # 10 mm in one tick: 33 × the speed limit
    recovery = fa.recovery_after(s, 1199, LIMITS)
    assert not recovery.no_jump
    assert recovery.max_ref_step_m == pytest.approx(0.01, rel=1e-6)
    assert not recovery.recovered


def test_a_reference_speed_jump_at_reengagement_is_caught() -> None:
    s = _signals()
    _gap(s, 999, 200, 50)
    s["sd_ref_m_s"][1049:1199] = 0.0  # held at rest, then 0.1 m/s at once: 33 × the accel limit
    recovery = fa.recovery_after(s, 1199, LIMITS)
    assert not recovery.no_jump
    assert recovery.max_ref_speed_step_m_s == pytest.approx(0.1)


def test_no_commands_after_the_fault_is_no_recovery() -> None:
    s = _signals()
    _gap(s, 999, 2001, 50)
    recovery = fa.recovery_after(s, 1100, LIMITS)
    assert not recovery.commands_resumed
    assert recovery.engaged_at_s is None
    assert not recovery.recovered


def test_peaks_and_rows_between() -> None:
    s = _signals()
    s["force_n"][1500] = -42.0
    s["sd_m_s"][1700] = 0.25
    rows = fa.rows_between(s, 1.4, 1.8)
    assert (rows.start, rows.stop) == (1400, 1801)
    assert fa.peaks(s, rows) == (42.0, 0.25)
    assert fa.peaks(s, fa.rows_between(s, 2.0, 2.5)) == (5.0, pytest.approx(0.1))


def test_the_master_link_down_time_per_feedback_gap() -> None:
    n = 2000
    master = {
        "tick": np.arange(n, dtype=float),
        "accepted": np.arange(1, n + 1, dtype=float),
        "link_up": np.ones(n),
    }
    assert fa.master_link_down_s(master, 0.05, DT_S) is None
    master["accepted"][501:] -= 99
    master["accepted"][501:600] = master["accepted"][500]
    master["link_up"][551:600] = 0.0
    assert fa.master_link_down_s(master, 0.05, DT_S) == pytest.approx(0.051)
    master["link_up"][551:600] = 1.0  # a master that kept rendering stale feedback
    assert fa.master_link_down_s(master, 0.05, DT_S) == float("inf")


def test_the_watchdog_margins_are_half_a_tick_clear_of_the_ticks_it_may_fire_on() -> None:
    margins = fa.watchdog_margins(0.05, DT_S)
    assert margins.hold_needed_gap_s == pytest.approx(0.0515)
    assert margins.expired_age_s == pytest.approx(0.0495)
    assert margins.master_gap_s == pytest.approx(0.0505)
