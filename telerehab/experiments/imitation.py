"""Imitation: the slave alone, driven by a learned skill, with the patient still on the drawer."""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from typing import Final

import numpy as np

from telerehab.config.slave import SlaveConfig
from telerehab.data.signals import SignalTable
from telerehab.experiments.demonstrations import tmkt_config
from telerehab.learning.skill import Skill
from telerehab.robot.columns import CONTACT_COLUMNS, STATE_COLUMNS
from telerehab.robot.station import SlaveStation
from telerehab.timing.clock import ClockMode, TimingStats, make_clock

IMITATION_COLUMNS: Final = (
    *STATE_COLUMNS,
    "cmd_velocity_m_s",
    "gmr_velocity_m_s",
    "gmr_variance_m2_s2",
    "gmr_log_marginal",
    *CONTACT_COLUMNS,
    "end_stop_force_n",
    "patient_force_n",
    "limits_active",
)
"""Columns of an imitation run, per tick: the applied state, what the skill commanded (the
stable policy's velocity), the plain GMR mean and variance at the query, the query's log
marginal likelihood log p(x) (an out-of-distribution flag), and the drawer's end-stop force."""

TOLERANCE_M: Final = 0.005
"""Reached: within this of the demonstrated goal, never past it by more [m]."""
REST_SPEED_M_S: Final = 0.001
"""At rest: slower than this over the final window [m/s]."""
END_STOP_FORCE_N: Final = 5.0
"""At rest: pressing on the drawer's end stop with no more than this [N]."""


@dataclass(frozen=True, slots=True)
class ImitationResult:
    """The outcome of one imitation run.

    Attributes:
        table: the per-tick signals (:data:`IMITATION_COLUMNS`).
        goal_m: the demonstrated mean final position [m].
        final_position_m: where the slave ended [m].
        overshoot_m: the farthest the slave went past the goal [m] (0 if never).
        rest_speed_m_s: the largest |speed| over the final window [m/s].
        end_stop_force_n: the largest end-stop force over the final window [N].
        peak_force_n: the largest |interaction force| over the run [N].
        settle_time_s: when the slave first came within 1 mm of the goal [s] (NaN: never).
        var_mean_m2_s2, var_max_m2_s2, var_min_m2_s2: GMR output variance over the motion
            (from the start to the first arrival within 1 mm of the goal, or the whole run).
        out_of_distribution_ticks: ticks whose query was less likely than every training
            point's (log p(x) below :attr:`Skill.ood_log_marginal`).
        timing: the loop clock's figures.
    """

    table: SignalTable
    goal_m: float
    final_position_m: float
    overshoot_m: float
    rest_speed_m_s: float
    end_stop_force_n: float
    peak_force_n: float
    settle_time_s: float
    var_mean_m2_s2: float
    var_max_m2_s2: float
    var_min_m2_s2: float
    out_of_distribution_ticks: int
    timing: TimingStats

    @property
    def reached(self) -> bool:
        """Within 5 mm of the goal, never past it by more than 5 mm, at rest, not pressing."""
        return (
            abs(self.final_position_m - self.goal_m) <= TOLERANCE_M
            and self.overshoot_m <= TOLERANCE_M
            and self.rest_speed_m_s < REST_SPEED_M_S
            and self.end_stop_force_n <= END_STOP_FORCE_N
        )

    def summary(self) -> dict[str, float | bool | int]:
        """The figures as a JSON-ready dict (positions in m, forces in N)."""
        return {
            "goal_m": self.goal_m,
            "final_position_m": self.final_position_m,
            "overshoot_m": self.overshoot_m,
            "rest_speed_m_s": self.rest_speed_m_s,
            "end_stop_force_n": self.end_stop_force_n,
            "peak_force_n": self.peak_force_n,
            "settle_time_s": self.settle_time_s,
            "var_mean_m2_s2": self.var_mean_m2_s2,
            "var_max_m2_s2": self.var_max_m2_s2,
            "var_min_m2_s2": self.var_min_m2_s2,
            "out_of_distribution_ticks": self.out_of_distribution_ticks,
            "reached": self.reached,
        }


def run_imitation(
    slave_cfg: SlaveConfig,
    skill: Skill,
    duration_s: float = 12.0,
    *,
    clock_mode: ClockMode = "lockstep",
    rest_window_s: float = 1.0,
    stop: threading.Event | None = None,
) -> ImitationResult:
    """Drive the slave alone with ``skill`` and measure how it ends.

    Each tick the skill's policy is queried with the slave's current position (from the
    controller's model, as in seed 003 Fig. 4) and the velocity it returns is the TMKT input of
    the impedance controller; the patient spring stays on. The GMR variance is recorded.

    Args:
        slave_cfg: the slave config (its controller is put in TMKT mode).
        skill: the learned skill.
        duration_s: simulated length [s].
        clock_mode: ``lockstep`` (as fast as possible) or ``realtime`` (1 kHz wall clock).
        rest_window_s: the final window over which rest is judged [s].
        stop: set it to end early.

    Returns:
        The run's signals and figures.
    """
    station = SlaveStation(tmkt_config(slave_cfg))
    dt = station.dt_s
    n = round(duration_s / dt)
    table = SignalTable(IMITATION_COLUMNS, n)
    policy = skill.policy
    gmr = skill.gmr
    sim = station.sim
    clock = make_clock(clock_mode, dt, slave_cfg.clock.on_time_tolerance_s)
    station.hold(False)
    x = station.s_ref_m
    q = np.empty(1)
    for tick in range(n):
        if stop is not None and stop.is_set():
            break
        clock.wait(tick)
        v_cmd, var = policy.velocity_and_variance(x)
        q[0] = x
        v_gmr, _ = gmr.predict_one(x)
        log_p = float(gmr.log_marginal(q[None, :])[0])
        s = station.tick(velocity_cmd_m_s=v_cmd)
        x = s.s_m
        table.append(
            (
                float(tick),
                s.time_s,
                time.time_ns() * 1e-9,
                s.s_m,
                s.sd_m_s,
                s.s_ref_m,
                s.sd_ref_m_s,
                v_cmd,
                v_gmr,
                var,
                log_p,
                s.force_n,
                s.drawer_m,
                sim.drawer_end_stop_force_n(),
                sim.patient_force_n,
                1.0 if s.limits_active else 0.0,
            )
        )
    return summarise(table, skill, dt, rest_window_s, clock.stats())


def summarise(
    table: SignalTable, skill: Skill, dt_s: float, rest_window_s: float, timing: TimingStats
) -> ImitationResult:
    """The figures of an imitation run from its signals."""
    policy = skill.policy
    goal = policy.goal_m
    x = table.column("s_m")
    if x.size == 0:
        nan = math.nan
        return ImitationResult(table, goal, nan, nan, nan, nan, nan, nan, nan, nan, nan, 0, timing)
    v = table.column("sd_m_s")
    var = table.column("gmr_variance_m2_s2")
    tail = max(1, min(x.size, round(rest_window_s / dt_s)))
    past = policy.direction * (x - goal)
    near = np.flatnonzero(np.abs(x - goal) <= 0.001)
    motion = slice(0, int(near[0]) + 1) if near.size else slice(None)
    floor = skill.ood_log_marginal
    return ImitationResult(
        table=table,
        goal_m=goal,
        final_position_m=float(x[-1]),
        overshoot_m=float(max(past.max(), 0.0)),
        rest_speed_m_s=float(np.abs(v[-tail:]).max()),
        end_stop_force_n=float(table.column("end_stop_force_n")[-tail:].max()),
        peak_force_n=float(np.abs(table.column("force_n")).max()),
        settle_time_s=float(near[0] * dt_s) if near.size else math.nan,
        var_mean_m2_s2=float(var[motion].mean()),
        var_max_m2_s2=float(var[motion].max()),
        var_min_m2_s2=float(var[motion].min()),
        out_of_distribution_ticks=int(np.count_nonzero(table.column("gmr_log_marginal") < floor)),
        timing=timing,
    )
