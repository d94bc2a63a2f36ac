"""The optimised per-tick code against straightforward re-derivations of the same equations.

The controller and the safety layer fuse and reorder their numpy work for speed; the references
below write each equation once, in plain numpy, as the module docstrings state them. On random
states (and sequences of them, so that the filters and the limit episodes evolve) both must agree:
to 1e-10 relative for the controller (the fused products round differently), exactly for the
safety layer (its rewrites are exact: float comparisons, min/max for clip, math.sqrt).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pinocchio as pin
import pytest

from telerehab.config.slave import (
    ControllerConfig,
    ModelErrorConfig,
    SafetyConfig,
    SlaveConfig,
    TDEConfig,
)
from telerehab.robot.robot_model import RobotDynamics, build_pinocchio_model
from telerehab.robot.safety import Limit, LimitMonitor, SafetyLayer
from telerehab.robot.station import SlaveStation
from telerehab.robot.tde_impedance import TaskFrame, TDEImpedanceController

F64 = np.ndarray
RTOL = 1e-10


def _assert_close(actual: F64 | float, expected: F64 | float) -> None:
    """Agreement to RTOL relative to the signal's scale (elements near zero compare absolutely)."""
    expected_arr = np.atleast_1d(np.asarray(expected, dtype=float))
    scale = max(float(np.max(np.abs(expected_arr))), 1e-300)
    np.testing.assert_allclose(actual, expected, rtol=RTOL, atol=RTOL * scale)


class ReferenceController:
    """TDE impedance control (tde_impedance.py's module docstring), one line per equation."""

    def __init__(
        self,
        cfg: ControllerConfig,
        dyn: RobotDynamics,
        task: TaskFrame,
        q_home: F64,
        mbar: F64,
        dt_s: float,
        q0: F64,
        qd0: F64,
    ) -> None:
        self.cfg, self.dyn, self.task, self.dt_s = cfg, dyn, task, dt_s
        self.q_home, self.mbar = q_home.copy(), mbar.copy()
        imp = cfg.tmkt_impedance if cfg.mode == "tmkt" else cfg.impedance
        self.imp = imp
        w_p = 2 * np.pi * imp.off_axis_frequency_hz
        w_r = 2 * np.pi * imp.rotation_frequency_hz
        z = imp.hold_damping_ratio
        w_n = 2 * np.pi * cfg.nullspace_frequency_hz
        self.kp_perp, self.kv_perp = w_p**2, 2 * z * w_p
        self.kp_rot, self.kv_rot = w_r**2, 2 * z * w_r
        self.kp_null, self.kv_null = w_n**2, 2 * w_n
        # τ(t−L) starts as the model's gravity torque, q̈(t−L) as zero.
        self.tau_prev = dyn.gravity(q0).copy()
        self.tau_f = self.tau_prev.copy()
        self.qdd_f = np.zeros(7)
        self.qd_prev = qd0.copy()

    def compute(
        self, q: F64, qd: F64, s_d: float, sd_d: float, sdd_d: float, f_axis: float,
        guard: F64 | None, force: F64 | None, torque: F64 | None,
    ) -> dict[str, F64 | float]:
        kin = self.dyn.kinematics(q, qd)
        J = kin.J_world_grip
        a, o = self.task.axis_world, self.task.origin_world_m
        v = J[:3] @ qd
        omega = J[3:] @ qd
        e_p = kin.position_world_m - o
        s = a @ e_p
        sd = a @ v
        e = s - s_d
        e_perp = e_p - s * a
        v_perp = v - sd * a
        r = pin.log3(kin.rotation_world @ self.task.rotation_ref_world.T)
        imp = self.imp
        xdd_a = sdd_d + (-imp.damping_n_s_m * (sd - sd_d) - imp.stiffness_n_m * e + f_axis) / (
            imp.mass_kg
        )
        xdd_cmd = np.concatenate([
            xdd_a * a - self.kv_perp * v_perp - self.kp_perp * e_perp,
            -self.kv_rot * omega - self.kp_rot * r,
        ])
        qdd0 = -self.kp_null * (q - self.q_home) - self.kv_null * qd
        if guard is not None:
            qdd0 = qdd0 + guard
        # u = q̈₀ + Jᵀ (J Jᵀ + λ²I)⁻¹ (ẍ_cmd − J̇q̇ − J q̈₀)
        u = qdd0 + J.T @ np.linalg.solve(
            J @ J.T + 1e-6 * np.eye(6), xdd_cmd - kin.Jdot_qd_world - J @ qdd0
        )
        qdd_meas = (qd - self.qd_prev) / self.dt_s
        self.qd_prev = qd.copy()
        al = self.cfg.tde.filter_alpha
        self.qdd_f = self.qdd_f + al * (qdd_meas - self.qdd_f)
        self.tau_f = self.tau_f + al * (self.tau_prev - self.tau_f)
        if self.cfg.tde.enabled:
            tau = self.mbar * u + (self.tau_f - self.mbar * self.qdd_f)
        else:
            tau = self.dyn.mass_matrix(q) @ u + self.dyn.nonlinear_effects(q, qd)
            if force is not None:
                tau = tau - J[:3].T @ force
            if torque is not None:
                tau = tau - J[3:].T @ torque
        return {
            "tau_nm": tau,
            "s_m": float(s),
            "sd_m_s": float(sd),
            "error_m": float(e),
            "off_axis_error_m": float(np.linalg.norm(e_perp)),
            "rotation_error_rad": float(np.linalg.norm(r)),
            "acc_axis_m_s2": float(xdd_a),
        }

    def commit(self, tau: F64) -> None:
        self.tau_prev = tau.copy()


CONTROLLER_CASES = {
    "tmkt_tde": SlaveConfig(),
    "rmkt_tde": SlaveConfig(controller=ControllerConfig(mode="rmkt_impedance")),
    "tmkt_model": SlaveConfig(
        model_error=ModelErrorConfig(mass_scale=1.3, inertia_scale=1.3),
        controller=ControllerConfig(tde=TDEConfig(enabled=False)),
    ),
    "rmkt_model_filter_off": SlaveConfig(
        controller=ControllerConfig(
            mode="rmkt_impedance", tde=TDEConfig(enabled=False, filter_alpha=1.0)
        )
    ),
}


@pytest.mark.parametrize("case", sorted(CONTROLLER_CASES))
def test_compute_matches_the_plain_equations_on_random_sequences(
    case: str, rng: np.random.Generator
) -> None:
    cfg = CONTROLLER_CASES[case]
    st = SlaveStation(cfg)
    mj = st.sim.model
    fast = TDEImpedanceController(
        cfg.controller, st.dynamics, st.task, st.q_home, st.mbar_kg_m2, st.dt_s
    )
    ref_dyn = RobotDynamics(build_pinocchio_model(mj, cfg.model_error))
    for _episode in range(5):
        q0 = st.q_home + rng.normal(0.0, 0.3, 7)
        qd0 = rng.normal(0.0, 0.5, 7)
        fast.reset(q0, qd0)
        ref = ReferenceController(
            cfg.controller, ref_dyn, st.task, st.q_home, st.mbar_kg_m2, st.dt_s, q0, qd0
        )
        q, qd = q0, qd0
        for k in range(40):
            # A random walk of the state, so that the backward difference sees both small
            # steps (as in a run) and the filters carry history.
            qd = qd + rng.normal(0.0, 0.05, 7)
            q = q + qd * st.dt_s
            args = (
                float(rng.uniform(-0.01, 0.25)),
                float(rng.normal(0.0, 0.1)),
                float(rng.normal(0.0, 1.0)),
                float(rng.normal(0.0, 20.0)),
            )
            guard = rng.normal(0.0, 5.0, 7) if k % 3 else None
            force = rng.normal(0.0, 10.0, 3) if k % 4 else None
            torque = rng.normal(0.0, 1.0, 3) if k % 5 else None
            out = fast.compute(q.copy(), qd.copy(), *args, guard, force, torque)
            want = ref.compute(q.copy(), qd.copy(), *args, guard, force, torque)
            _assert_close(out.tau_nm, want["tau_nm"])
            for name in (
                "s_m", "sd_m_s", "error_m", "off_axis_error_m", "rotation_error_rad",
                "acc_axis_m_s2",
            ):
                _assert_close(getattr(out, name), want[name])
            applied = out.tau_nm + rng.normal(0.0, 1.0, 7)  # as if saturated differently
            fast.commit(applied)
            ref.commit(applied)


def test_reset_after_a_run_forgets_the_history(rng: np.random.Generator) -> None:
    st = SlaveStation(SlaveConfig())
    c = st.controller
    for _ in range(20):
        st.tick(0.05)
    q0 = st.q_home + rng.normal(0.0, 0.1, 7)
    c.reset(q0, np.zeros(7))
    # The filters restart from τ(t−L) = g(q0), q̈(t−L) = 0, as a fresh reference's do.
    out = c.compute(q0, np.zeros(7), 0.0, 0.0, 0.0, 0.0)
    ref = ReferenceController(
        st.cfg.controller, RobotDynamics(build_pinocchio_model(st.sim.model)), st.task,
        st.q_home, st.mbar_kg_m2, st.dt_s, q0, np.zeros(7),
    )
    _assert_close(
        out.tau_nm, ref.compute(q0, np.zeros(7), 0.0, 0.0, 0.0, 0.0, None, None, None)["tau_nm"]
    )


# ---------------------------------------------------------------------------- safety layer
class ReferenceSafety:
    """The safety layer's limits in plain numpy (with the real monitor, tested on its own)."""

    def __init__(self, layer: SafetyLayer) -> None:
        self.layer = layer
        self.monitor = LimitMonitor()
        self.sd_prev = 0.0

    def limit_reference(
        self, s: float, s_d: float, sd_d: float, sdd_d: float, f: float, t: float,
        integrate: bool,
    ) -> tuple[float, float, float]:
        cfg, lay, mon = self.layer.cfg, self.layer, self.monitor
        hit = abs(sd_d) > cfg.max_speed_m_s
        if hit:
            sd_d, sdd_d = float(np.clip(sd_d, -cfg.max_speed_m_s, cfg.max_speed_m_s)), 0.0
        mon.update(Limit.SPEED, hit, t)
        dv_max = cfg.max_accel_m_s2 * lay.dt_s
        dv = sd_d - self.sd_prev
        hit = abs(dv) > dv_max * (1.0 + 1e-9)
        if hit:
            sd_d = self.sd_prev + float(np.sign(dv)) * dv_max
            sdd_d = (sd_d - self.sd_prev) / lay.dt_s
        mon.update(Limit.ACCELERATION, hit, t)
        if integrate:
            s_d += sd_d * lay.dt_s
        d_left = max(lay.s_max_m - s_d, 0.0) if sd_d > 0.0 else max(s_d - lay.s_min_m, 0.0)
        v_cap = float(np.sqrt(2.0 * cfg.approach_accel_m_s2 * d_left)) + cfg.contact_speed_m_s
        outside = not lay.s_min_m <= s_d <= lay.s_max_m
        hit = outside or abs(sd_d) > v_cap
        if abs(sd_d) > v_cap:
            sd_d, sdd_d = float(np.sign(sd_d)) * v_cap, 0.0
        if outside:
            s_d, sd_d, sdd_d = float(np.clip(s_d, lay.s_min_m, lay.s_max_m)), 0.0, 0.0
        mon.update(Limit.WORKSPACE, hit, t)
        offset = s_d - s
        pushing = f * sd_d < 0.0 and abs(f) > 0.8 * cfg.max_force_n
        hit = abs(offset) > lay.max_offset_m or pushing
        if hit:
            if abs(offset) > lay.max_offset_m:
                s_d = s + float(np.sign(offset)) * lay.max_offset_m
            if pushing or offset * sd_d > 0.0:
                sd_d, sdd_d = 0.0, 0.0
        mon.update(Limit.FORCE, hit, t)
        self.sd_prev = sd_d
        return s_d, sd_d, sdd_d

    def joint_guard_accel(self, q: F64, qd: F64, out: F64, t: float) -> None:
        lay = self.layer
        below, above = q < lay.q_lo, q > lay.q_hi
        out += np.where(below, 400.0 * (lay.q_lo - q) - 40.0 * np.minimum(qd, 0.0), 0.0)
        out += np.where(above, 400.0 * (lay.q_hi - q) - 40.0 * np.maximum(qd, 0.0), 0.0)
        self.monitor.update(Limit.JOINT_POSITION, bool(np.any(below | above)), t)
        over = np.abs(qd) > lay.qd_max
        out -= 100.0 * np.sign(qd) * np.maximum(np.abs(qd) - lay.qd_max, 0.0)
        self.monitor.update(Limit.JOINT_VELOCITY, bool(np.any(over)), t)

    def saturate_torque(self, tau: F64, t: float) -> bool:
        lim = self.layer.torque_limit_nm
        hit = bool(np.any(np.abs(tau) > lim))
        tau[:] = np.clip(tau, -lim, lim)
        self.monitor.update(Limit.TORQUE, hit, t)
        return hit


def _layer(cfg: SafetyConfig) -> SafetyLayer:
    lo = np.array([-3.1, -1.9, -2.9, -1.5, -1.5, -1.9, -1.5])
    hi = -lo
    return SafetyLayer(
        cfg, np.array([0.68, 0.0, 0.5]), np.array([-1.0, 0.0, 0.0]), 3000.0,
        np.array([120.0, 120.0, 60.0, 60.0, 30.0, 30.0, 15.0]), lo, hi, np.full(7, 3.5), 0.001,
    )


def _assert_same_monitor(a: LimitMonitor, b: LimitMonitor) -> None:
    assert a.report() == b.report()
    assert a.any_active() == b.any_active()


def test_limit_reference_is_exactly_the_plain_rules(rng: np.random.Generator) -> None:
    layer = _layer(SafetyConfig(max_force_n=30.0))
    ref = ReferenceSafety(_layer(SafetyConfig(max_force_n=30.0)))
    for k in range(5000):
        # Requests around and beyond every limit: speed ±0.6 (limit 0.3), positions past the
        # soft limits, offsets past the spring's share of the force limit, large forces.
        args = (
            float(rng.uniform(-0.05, 0.3)),
            float(rng.uniform(-0.05, 0.3)),
            float(rng.normal(0.0, 0.25)) if k % 7 else 0.0,
            float(rng.normal(0.0, 2.0)),
            float(rng.normal(0.0, 30.0)),
            k * 0.001,
            bool(rng.integers(2)),
        )
        got = layer.limit_reference(*args)
        want = ref.limit_reference(*args)
        assert got == want
    _assert_same_monitor(layer.monitor, ref.monitor)
    report = layer.monitor.report()
    for limit in (Limit.SPEED, Limit.ACCELERATION, Limit.WORKSPACE, Limit.FORCE):
        assert 0 < report[limit.label].ticks < 5000, limit.label


def test_joint_guard_and_torque_saturation_are_exactly_the_plain_rules(
    rng: np.random.Generator,
) -> None:
    layer = _layer(SafetyConfig(joint_margin_rad=0.3))
    ref = ReferenceSafety(_layer(SafetyConfig(joint_margin_rad=0.3)))
    for k in range(3000):
        # Mostly inside (the early exit), sometimes past a joint limit, a speed or a torque.
        wide = k % 5 == 0
        pad = 0.2 if wide else -0.05
        q = rng.uniform(layer.q_lo - pad, layer.q_hi + pad)
        qd = rng.normal(0.0, 3.0 if wide else 0.5, 7)
        base = rng.normal(0.0, 1.0, 7)
        got, want = base.copy(), base.copy()
        layer.joint_guard_accel(q, qd, got, k * 0.001)
        ref.joint_guard_accel(q, qd, want, k * 0.001)
        np.testing.assert_array_equal(got, want)
        tau = rng.normal(0.0, 80.0 if wide else 10.0, 7)
        tau_got, tau_want = tau.copy(), tau.copy()
        assert layer.saturate_torque(tau_got, k * 0.001) == ref.saturate_torque(
            tau_want, k * 0.001
        )
        np.testing.assert_array_equal(tau_got, tau_want)
    _assert_same_monitor(layer.monitor, ref.monitor)
    report = layer.monitor.report()
    for limit in (Limit.JOINT_POSITION, Limit.JOINT_VELOCITY, Limit.TORQUE):
        assert 0 < report[limit.label].ticks < 3000, limit.label


# ---------------------------------------------------------------------------- the whole tick
def test_tick_reads_the_axis_force_and_applies_the_saturated_torque(
    rng: np.random.Generator,
) -> None:
    cfg = SlaveConfig(
        controller=ControllerConfig(mode="rmkt_impedance"), safety=SafetyConfig(torque_scale=0.22)
    )
    st = SlaveStation(cfg)
    axis = st.task.axis_world
    clipped = 0
    for k in range(600):
        force, _ = st.sim.wrist_wrench_world()  # a fresh reading, before the tick
        acc_prev = st.controller.out.acc_axis_m_s2
        push = rng.normal(0.0, 15.0, 3) + (30.0 * axis if k > 300 else 0.0)
        state = st.tick(hand_force_world_n=push)
        # F_a = a·F + m_ee ẍ_prev; the applied torque is the controller's, clipped.
        assert state.force_n == pytest.approx(
            float(axis @ force) + st.sim.ee_mass_kg * acc_prev, rel=RTOL, abs=1e-12
        )
        lim = st.safety.torque_limit_nm
        applied = np.clip(st.controller.out.tau_nm, -lim, lim)
        np.testing.assert_array_equal(st.sim.data.ctrl[:7], applied)
        np.testing.assert_array_equal(st.sim.data.xfrc_applied[st.sim.ee_body, :3], push)
        assert state.drawer_m == float(st.sim.data.qpos[st.sim.drawer_qpos_adr])
        assert state.s_m == st.controller.out.s_m
        assert state.limits_active == st.safety.monitor.any_active()
        clipped += int(np.any(np.abs(st.controller.out.tau_nm) > lim))
    assert clipped > 0


def test_station_state_fields_are_in_constructor_order() -> None:
    # tick() builds StationState positionally; this pins the field order it relies on.
    from telerehab.robot.station import StationState

    assert [f.name for f in dataclasses.fields(StationState)] == [
        "time_s", "s_m", "sd_m_s", "s_ref_m", "sd_ref_m_s", "force_n", "drawer_m", "error_m",
        "off_axis_m", "rotation_error_rad", "limits_active",
    ]
    assert math.isfinite(SlaveStation(SlaveConfig()).tick(0.0).time_s)
