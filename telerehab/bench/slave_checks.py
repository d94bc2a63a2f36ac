"""Scripted slave runs that show what the controller does: impedance, tracking, TDE, safety, speed.

Each function runs the real station (MuJoCo physics, Pinocchio model, TDE controller, safety) and
returns plain numbers; the tests assert on them and ``telerehab bench slave`` prints them.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

import mujoco
import numpy as np
from scipy import signal

from telerehab.config.slave import (
    ControllerConfig,
    ImpedanceConfig,
    ModelErrorConfig,
    SimConfig,
    SlaveConfig,
)
from telerehab.robot.rehab_sim import load_model, mujoco_warnings
from telerehab.robot.station import SlaveStation

VelocityProfile = Callable[[float], float]


def scene_warnings(scene: str, duration_s: float = 1.0) -> dict[str, int]:
    """Step a scene with zero controls for ``duration_s`` of simulated time; MuJoCo's warnings.

    Returns:
        Warning name → count (empty when there were none).
    """
    m = load_model(scene)
    d = mujoco.MjData(m)
    if m.nkey:
        mujoco.mj_resetDataKeyframe(m, d, 0)
    for _ in range(int(round(duration_s / m.opt.timestep))):
        mujoco.mj_step(m, d)
    return mujoco_warnings(d)


def second_order_step(mass_kg: float, damping_n_s_m: float, stiffness_n_m: float,
                      force_n: float, t_s: np.ndarray) -> np.ndarray:
    """The target impedance's response M ë + B ė + K e = F to a force step, sampled at ``t_s``."""
    system = signal.lti([force_n], [mass_kg, damping_n_s_m, stiffness_n_m])
    _, y = signal.step(system, T=t_s)
    return np.asarray(y, dtype=float)


def rise_and_overshoot(t_s: np.ndarray, x_m: np.ndarray, final_m: float) -> tuple[float, float]:
    """10–90 % rise time [s] and overshoot (fraction of the final value) of a step response."""
    i10 = int(np.argmax(x_m >= 0.1 * final_m))
    i90 = int(np.argmax(x_m >= 0.9 * final_m))
    return float(t_s[i90] - t_s[i10]), float(x_m.max() / final_m - 1.0)


def rmkt_step_response(
    force_n: float = 20.0,
    mass_kg: float = 2.0,
    damping_n_s_m: float = 20.0,
    stiffness_n_m: float = 600.0,
    duration_s: float = 2.5,
) -> dict[str, float]:
    """RMKT with the drawer detached: a constant push along the task axis from t = 0.2 s.

    Returns:
        Steady displacement (measured and F/K_d), rise time and overshoot (measured and of the
        ideal second-order target), and the worst off-axis [m] and orientation [deg] drift.
    """
    cfg = SlaveConfig(
        sim=SimConfig(drawer_attached=False),
        controller=ControllerConfig(
            mode="rmkt_impedance",
            impedance=ImpedanceConfig(
                mass_kg=mass_kg, damping_n_s_m=damping_n_s_m, stiffness_n_m=stiffness_n_m
            ),
        ),
    )
    st = SlaveStation(cfg)
    push = force_n * st.task.axis_world
    t0_ticks = int(round(0.2 / st.dt_s))
    n = int(round(duration_s / st.dt_s))
    s = np.zeros(n)
    off = np.zeros(n)
    rot = np.zeros(n)
    for k in range(n):
        state = st.tick(hand_force_world_n=push if k >= t0_ticks else None)
        s[k], off[k], rot[k] = state.s_m, state.off_axis_m, state.rotation_error_rad
    t = np.arange(n - t0_ticks) * st.dt_s
    x = s[t0_ticks:]
    ideal = second_order_step(mass_kg, damping_n_s_m, stiffness_n_m, force_n, t)
    final = force_n / stiffness_n_m
    rise, over = rise_and_overshoot(t, x, final)
    rise_i, over_i = rise_and_overshoot(t, ideal, final)
    tail = x[-int(0.3 / st.dt_s):]
    return {
        "steady_displacement_m": float(tail.mean()),
        "expected_displacement_m": final,
        "rise_time_s": rise,
        "expected_rise_time_s": rise_i,
        "overshoot": over,
        "expected_overshoot": over_i,
        "max_off_axis_m": float(off.max()),
        "max_rotation_deg": float(np.degrees(rot.max())),
    }


def trapezoid_profile(peak_m_s: float = 0.1, ramp_s: float = 1.0, hold_s: float = 1.5,
                      tail_m_s: float = 0.02) -> VelocityProfile:
    """Velocity ramp up, hold, ramp down, then a slow push on towards the end stop [m/s]."""

    def v(t: float) -> float:
        if t < ramp_s:
            return peak_m_s * t / ramp_s
        if t < ramp_s + hold_s:
            return peak_m_s
        if t < 2 * ramp_s + hold_s:
            return max(peak_m_s * (2 * ramp_s + hold_s - t) / ramp_s, tail_m_s)
        return tail_m_s

    return v


def sine_profile(amplitude_m_s: float = 0.1, frequency_hz: float = 0.5) -> VelocityProfile:
    """v(t) = A sin(2π f t): the drawer opens and closes between 0 and 2A/(2πf) [m/s]."""
    return lambda t: amplitude_m_s * float(np.sin(2 * np.pi * frequency_hz * t))


@dataclasses.dataclass(frozen=True, slots=True)
class TrackingRun:
    """One TMKT run's signals, each shape (n,).

    Attributes:
        time_s: simulated time [s].
        velocity_m_s: grip velocity along the axis [m/s].
        velocity_ref_m_s: applied reference velocity [m/s].
        velocity_cmd_m_s: requested velocity [m/s].
        error_m: s − s_ref [m].
        force_n: interaction force along the axis [N].
        drawer_m: drawer opening [m].
        limit_episodes: safety limit name → episodes.
    """

    time_s: np.ndarray
    velocity_m_s: np.ndarray
    velocity_ref_m_s: np.ndarray
    velocity_cmd_m_s: np.ndarray
    error_m: np.ndarray
    force_n: np.ndarray
    drawer_m: np.ndarray
    limit_episodes: dict[str, int]


def run_tmkt(cfg: SlaveConfig, profile: VelocityProfile, duration_s: float) -> TrackingRun:
    """Drive the slave in TMKT with a scripted desired velocity for ``duration_s``."""
    st = SlaveStation(dataclasses.replace(
        cfg, controller=dataclasses.replace(cfg.controller, mode="tmkt")
    ))
    n = int(round(duration_s / st.dt_s))
    out = np.zeros((7, n))
    for k in range(n):
        v_cmd = profile(k * st.dt_s)
        s = st.tick(v_cmd)
        out[:, k] = (s.time_s, s.sd_m_s, s.sd_ref_m_s, v_cmd, s.error_m, s.force_n, s.drawer_m)
    episodes = {k: v.episodes for k, v in st.safety.monitor.report().items() if v.episodes}
    return TrackingRun(out[0], out[1], out[2], out[3], out[4], out[5], out[6], episodes)


def rms(x: np.ndarray) -> float:
    """Root mean square."""
    return float(np.sqrt(np.mean(np.square(x))))


def tmkt_tracking() -> dict[str, float]:
    """TMKT with the drawer attached (friction and patient on): ramp and 0.5 Hz sine.

    Returns:
        RMS velocity error as a share of the peak velocity for each, and the final drawer
        opening after the ramp run asked for the full travel.
    """
    cfg = SlaveConfig()
    ramp = run_tmkt(cfg, trapezoid_profile(), 5.0)
    sine = run_tmkt(cfg, sine_profile(), 6.0)
    # The ramp is scored while the profile runs (3.5 s); after it the slave keeps pushing
    # slowly into the end stop, where the drawer (rightly) no longer follows.
    ramp_part = ramp.time_s < 3.5
    return {
        "ramp_rms_velocity_error_pct": 100
        * rms(ramp.velocity_m_s[ramp_part] - ramp.velocity_cmd_m_s[ramp_part])
        / float(np.abs(ramp.velocity_cmd_m_s).max()),
        "sine_rms_velocity_error_pct": 100 * rms(sine.velocity_m_s - sine.velocity_cmd_m_s)
        / float(np.abs(sine.velocity_cmd_m_s).max()),
        "ramp_final_drawer_m": float(ramp.drawer_m[-1]),
        "drawer_travel_m": 0.25,
    }


def tde_vs_model() -> dict[str, float]:
    """TMKT sine with the model off by +30 % in masses and inertias and no friction in it.

    Returns:
        RMS tracking error s − s_ref [m] with TDE and with the same controller using the model.
    """
    err = ModelErrorConfig(mass_scale=1.3, inertia_scale=1.3)
    out = {}
    for key, enabled in (("tde_rms_error_m", True), ("no_tde_rms_error_m", False)):
        base = SlaveConfig(model_error=err)
        ctrl = dataclasses.replace(
            base.controller, tde=dataclasses.replace(base.controller.tde, enabled=enabled)
        )
        run = run_tmkt(dataclasses.replace(base, controller=ctrl), sine_profile(), 6.0)
        out[key] = rms(run.error_m)
    return out


def safety_checks() -> dict[str, float]:
    """A desired velocity 10× the limit, and the drawer driven into its end stop.

    Returns:
        The speed limit, the largest applied reference and measured grip speeds, the force
        limit and the largest measured interaction force, and the final drawer opening.
    """
    cfg = SlaveConfig()
    limit = cfg.safety.speed_limit_m_s("tmkt")
    run = run_tmkt(cfg, lambda t: 10.0 * limit, 3.0)
    return {
        "max_speed_limit_m_s": limit,
        "max_reference_speed_m_s": float(np.abs(run.velocity_ref_m_s).max()),
        "max_measured_speed_m_s": float(np.abs(run.velocity_m_s).max()),
        "max_force_limit_n": cfg.safety.max_force_n,
        "end_stop_max_force_n": float(np.abs(run.force_n).max()),
        "end_stop_final_drawer_m": float(run.drawer_m[-1]),
    }


def tick_timing(duration_s: float = 5.0) -> dict[str, float]:
    """Time whole slave ticks (physics step, dynamics, controller, safety) in TMKT.

    Returns:
        Median and 99th percentile tick time [µs] and the real-time factor (simulated seconds
        per wall-clock second) of the slave alone.
    """
    st = SlaveStation(SlaveConfig())
    n = int(round(duration_s / st.dt_s))
    profile = sine_profile()
    times = np.zeros(n)
    clock = time.perf_counter_ns
    start = clock()
    for k in range(n):
        t0 = clock()
        st.tick(profile(k * st.dt_s))
        times[k] = clock() - t0
    wall_s = (clock() - start) * 1e-9
    return {
        "tick_us_median": float(np.median(times) * 1e-3),
        "tick_us_p99": float(np.percentile(times, 99) * 1e-3),
        "realtime_factor": duration_s / wall_s,
    }
