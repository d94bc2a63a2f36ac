"""The controller's promises, on the real station (MuJoCo physics, Pinocchio model, TDE)."""

import dataclasses

import numpy as np
import pytest

from telerehab.bench import slave_checks as checks
from telerehab.config.slave import (
    ControllerConfig,
    PatientConfig,
    SafetyConfig,
    SimConfig,
    SlaveConfig,
)
from telerehab.robot.safety import Limit, LimitMonitor, SafetyLayer
from telerehab.robot.station import SlaveStation


def test_rmkt_push_gives_f_over_k_and_the_target_step_response() -> None:
    r = checks.rmkt_step_response(force_n=20.0, mass_kg=2.0, damping_n_s_m=20.0,
                                  stiffness_n_m=600.0)
    assert r["steady_displacement_m"] == pytest.approx(r["expected_displacement_m"], rel=0.05)
    assert r["rise_time_s"] == pytest.approx(r["expected_rise_time_s"], rel=0.10)
    assert r["overshoot"] == pytest.approx(r["expected_overshoot"], rel=0.10)
    assert r["max_off_axis_m"] <= 0.002
    assert r["max_rotation_deg"] <= 1.0


def test_tmkt_tracks_ramp_and_sine_and_opens_the_drawer() -> None:
    r = checks.tmkt_tracking()
    assert r["ramp_rms_velocity_error_pct"] <= 5.0
    assert r["sine_rms_velocity_error_pct"] <= 5.0
    assert r["ramp_final_drawer_m"] == pytest.approx(r["drawer_travel_m"], abs=0.002)


def test_tde_beats_the_imperfect_model_by_three_times() -> None:
    r = checks.tde_vs_model()
    assert r["tde_rms_error_m"] <= r["no_tde_rms_error_m"] / 3.0


def test_speed_clamped_and_end_stop_force_bounded() -> None:
    r = checks.safety_checks()
    assert r["max_reference_speed_m_s"] == pytest.approx(r["max_speed_limit_m_s"], rel=1e-9)
    assert r["max_measured_speed_m_s"] <= 1.1 * r["max_speed_limit_m_s"]
    assert r["end_stop_max_force_n"] <= 1.1 * r["max_force_limit_n"]
    assert r["end_stop_final_drawer_m"] == pytest.approx(0.25, abs=0.002)


def test_force_limit_bounds_the_sustained_push_for_a_lower_maximum() -> None:
    # The soft limit sits 2 mm past the end stop, so give the reference room to push on: the
    # force limit alone must then bound what the slave keeps pressing with (the brief impact
    # at contact speed is bounded by the approach braking, checked above).
    cfg = SlaveConfig(safety=SafetyConfig(max_force_n=15.0, axis_range_m=(-0.002, 0.30)))
    run = checks.run_tmkt(cfg, lambda t: 0.2, 4.0)
    settled = run.time_s > 3.0  # the end stop is met at ~2.1 s at the TMKT speed limit
    assert np.abs(run.force_n[settled]).max() <= 1.1 * 15.0
    assert run.limit_episodes.get("force", 0) >= 1


def test_first_tick_does_not_jump() -> None:
    # No external force at start (patient off): the first torque must be the gravity torque.
    st = SlaveStation(SlaveConfig(patient=PatientConfig(enabled=False)))
    q0 = st.sim.q_rad.copy()
    st.tick(0.0)
    tau_first = st._tau.copy()
    gravity = st.dynamics.gravity(q0)
    np.testing.assert_allclose(tau_first, gravity, atol=0.5)
    for _ in range(200):
        s = st.tick(0.0)
    assert abs(s.sd_m_s) < 1e-3
    assert abs(s.error_m) < 3e-3


def test_safe_hold_stops_the_reference() -> None:
    st = SlaveStation(SlaveConfig())
    for _ in range(500):
        st.tick(0.1)
    st.hold(True)
    for _ in range(300):
        s = st.tick(0.3)
    assert abs(s.sd_ref_m_s) == 0.0
    assert abs(s.sd_m_s) < 1e-3


def test_admittance_mode_moves_at_force_over_psi() -> None:
    cfg = SlaveConfig(
        sim=SimConfig(drawer_attached=False),
        controller=ControllerConfig(mode="rmkt_admittance"),
    )
    st = SlaveStation(cfg)
    push = 20.0 * st.task.axis_world
    for _ in range(1500):
        s = st.tick(hand_force_world_n=push)
    # Λ = 0: ẋ = (f − Γx)/Ψ with Ψ = 5000 N·s/m, Γ = 100 N/m.
    expected = (20.0 - 100.0 * s.s_ref_m) / 5000.0
    assert s.sd_ref_m_s == pytest.approx(expected, rel=0.05)
    assert s.sd_m_s == pytest.approx(expected, rel=0.1)


def test_limit_monitor_counts_a_chattering_limit_as_one_episode() -> None:
    mon = LimitMonitor(release_ticks=10)
    for k in range(50):
        mon.update(Limit.TORQUE, k % 2 == 0, k * 0.001)
    for k in range(20):
        mon.update(Limit.TORQUE, False, 0.05 + k * 0.001)
    mon.update(Limit.TORQUE, True, 0.1)
    rep = mon.report()["torque"]
    assert rep.episodes == 2
    assert rep.ticks == 26


def test_workspace_box_bounds_the_reference_line() -> None:
    cfg = SafetyConfig(workspace_min_m=(0.5, -1, -1), workspace_max_m=(0.9, 1, 1),
                       axis_range_m=(-1.0, 1.0))
    layer = SafetyLayer(cfg, np.array([0.68, 0, 0.5]), np.array([-1.0, 0, 0]), 600.0,
                        np.full(7, 10.0), np.full(7, -3.0), np.full(7, 3.0), np.full(7, 3.0),
                        0.001)
    assert layer.s_max_m == pytest.approx(0.18)
    assert layer.s_min_m == pytest.approx(-0.22)
    s_d, sd_d, _ = layer.limit_reference(0.18, 0.5, 0.0, 0.0, 0.0, 0.0)
    assert s_d == pytest.approx(0.18)
    assert dataclasses.asdict(layer.monitor.report()["workspace"])["episodes"] == 1
