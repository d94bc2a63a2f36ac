"""Cartesian impedance control with time-delay estimation (seed 003 eq. 3, references.md §2).

Per tick, with e = x − x_d along the task axis a and the grip's full pose held elsewhere:

    ẍ_cmd,a   = ẍ_d + M_d⁻¹ (−B_d ė − K_d e + F_e,a)        (task axis; F_e,a = 0 when not fed)
    ẍ_cmd,⊥   = −2ζω_⊥ ẋ_⊥ − ω_⊥² e_⊥                       (other translations, stiff)
    ω̇_cmd     = −2ζω_r ω − ω_r² log(R R_refᵀ)                 (orientation, stiff)
    u         = q̈₀ + Jᵀ (J Jᵀ + λ²I)⁻¹ (ẍ_cmd − J̇q̇ − J q̈₀)   (q̈₀: null-space posture pull)
    TDE on:   τ = M̄ u + Ĥ,   Ĥ = LPF(τ(t−L)) − M̄ LPF(q̈(t−L))
    TDE off:  τ = M̂(q) u + ĥ(q, q̇) − Jᵀ F_ext              (the imperfect Pinocchio model)

TDE cancels every external force, so compliance to F_e exists only where F_e is fed in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from telerehab.config.slave import ControllerConfig
from telerehab.robot.robot_model import RobotDynamics

F64 = NDArray[np.float64]
_DLS_DAMPING = 1e-6  # λ² of the damped pseudo-inverse [m²]


@dataclass(frozen=True, slots=True)
class TaskFrame:
    """The task line and the held orientation.

    Attributes:
        origin_world_m: grip position at s = 0, shape (3,) [m].
        axis_world: unit task axis (drawer opening direction), shape (3,).
        rotation_ref_world: orientation to hold, shape (3, 3).
    """

    origin_world_m: F64
    axis_world: F64
    rotation_ref_world: F64


@dataclass(slots=True)
class ControlOutput:
    """What the controller computed at one tick (arrays are reused between ticks: copy to keep).

    Attributes:
        tau_nm: joint torques before saturation, shape (7,) [N·m].
        s_m: grip position along the task axis [m].
        sd_m_s: grip velocity along the task axis [m/s].
        error_m: tracking error s − s_d [m].
        off_axis_error_m: distance of the grip from the task line [m].
        rotation_error_rad: orientation error angle [rad].
        acc_axis_m_s2: commanded grip acceleration along the task axis [m/s²].
    """

    tau_nm: F64
    s_m: float = 0.0
    sd_m_s: float = 0.0
    error_m: float = 0.0
    off_axis_error_m: float = 0.0
    rotation_error_rad: float = 0.0
    acc_axis_m_s2: float = 0.0


class TDEImpedanceController:
    """Task-space impedance with TDE (or model-based compensation) for the 7-DOF slave.

    Args:
        cfg: controller settings (impedance, TDE, null space).
        dynamics: the controller's robot model.
        task: the task line and orientation to hold.
        q_home_rad: null-space posture, shape (7,) [rad].
        mbar_kg_m2: TDE gain, constant diagonal M̄, shape (7,) [kg·m²].
        dt_s: control period [s].
    """

    def __init__(
        self,
        cfg: ControllerConfig,
        dynamics: RobotDynamics,
        task: TaskFrame,
        q_home_rad: F64,
        mbar_kg_m2: F64,
        dt_s: float,
    ) -> None:
        self.cfg = cfg
        self.dyn = dynamics
        self.task = task
        self.q_home = np.array(q_home_rad, dtype=float)
        self.mbar = np.array(mbar_kg_m2, dtype=float)
        self.dt_s = dt_s
        imp = cfg.tmkt_impedance if cfg.mode == "tmkt" else cfg.impedance
        self._md, self._bd, self._kd = imp.mass_kg, imp.damping_n_s_m, imp.stiffness_n_m
        w_p = 2 * np.pi * imp.off_axis_frequency_hz
        w_r = 2 * np.pi * imp.rotation_frequency_hz
        z = imp.hold_damping_ratio
        self._kp_perp, self._kv_perp = w_p**2, 2 * z * w_p
        self._kp_rot, self._kv_rot = w_r**2, 2 * z * w_r
        w_n = 2 * np.pi * cfg.nullspace_frequency_hz
        self._kp_null, self._kv_null = w_n**2, 2 * w_n
        self._alpha = cfg.tde.filter_alpha
        self._axis = np.array(task.axis_world, dtype=float)
        self._origin = np.array(task.origin_world_m, dtype=float)
        # The task line as Python floats: the per-tick 3-vector algebra is cheaper in floats.
        self._axis_xyz = tuple(self._axis.tolist())
        self._origin_xyz = tuple(self._origin.tolist())
        self._rot_ref = np.array(task.rotation_ref_world, dtype=float)
        self._eye6 = np.eye(6) * _DLS_DAMPING
        # Per-tick buffers (the hot path allocates nothing). Vectors that enter the same
        # product are rows of one matrix, so that one call serves several of them:
        #   rows = [q_home − q; q̇; J (6 rows); q̈₀; −q̈_f; τ_f / M̄], (11, 7)
        #   q̈₀ = [k_p,n, −k_v,n] · rows[0:2]                        (posture pull)
        #   rows[1:9] Jᵀ = [(J q̇)ᵀ; J Jᵀ; (J q̈₀)ᵀ], (8, 6)
        #   u = [y; 1] · rows[2:9] = Jᵀ y + q̈₀, (7,)
        #   TDE: τ = M̄ ∘ ([y; 1; 1; 1] · rows[2:11]) = M̄ (u − q̈_f) + τ_f, (7,)
        # The TDE filters' state is kept in the form that product wants, [−q̈_f; τ_f / M̄].
        # Products of these small matrices use MuJoCo's plain C loops (mju_mulMat*), which
        # cost less per call than numpy's matmul.
        self._rows = np.zeros((11, 7))
        self._home_err, self._qd_prev = self._rows[0], self._rows[1]
        self._jac_rows, self._qdd0 = self._rows[2:8], self._rows[8]
        # The row blocks the products use, as views made once (slicing costs a call).
        self._rows_null, self._rows_jac_in, self._rows_u, self._rows_tde = (
            self._rows[:2], self._rows[1:9], self._rows[2:9], self._rows[2:]
        )
        self._null_gains = np.array([self._kp_null, -self._kv_null])
        self._products = np.zeros((8, 6))
        self._jjt = self._products[1:7]
        self._twist, self._jqdd0 = self._products[0], self._products[7]
        self._y9 = np.ones(9)  # [y; 1; 1; 1]
        self._y = self._y9[:6]
        self._y1 = self._y9[:7]  # [y; 1]
        self._acc = np.zeros(6)
        self._u = np.zeros(7)
        self._rot_err = np.zeros((3, 3))
        # [−q̈(t−L) by backward difference; τ(t−L) / M̄] and their low-passed values.
        self._filt_in = np.zeros((2, 7))
        self._qdd_meas_neg, self._tau_prev_scaled = self._filt_in[0], self._filt_in[1]
        self._filt = self._rows[9:11]
        self._qdd_f_neg, self._tau_f_scaled = self._filt[0], self._filt[1]
        self._filt_step = np.zeros((2, 7))
        # dt and α as 0-d arrays: an array operand is cheaper for numpy than a Python float
        # (no scalar conversion per call) and divides and multiplies by the same float64.
        self._dt_arr = np.array(float(dt_s))
        self._alpha_arr = np.array(float(self._alpha))
        self.out = ControlOutput(tau_nm=np.zeros(7))
        self.tde_enabled = cfg.tde.enabled
        self.reset(self.q_home, np.zeros(7))

    def reset(self, q: F64, qd: F64) -> None:
        """Start from rest at (q, q̇): τ(t−L) is the model's gravity torque, q̈(t−L) = 0.

        With the reference starting at the current grip pose this makes the first torque the
        gravity torque: no jump at the first tick.
        """
        np.divide(self.dyn.gravity(np.asarray(q, dtype=float)), self.mbar, self._tau_prev_scaled)
        self._tau_f_scaled[:] = self._tau_prev_scaled
        self._qdd_f_neg[:] = 0.0
        self._qd_prev[:] = qd
        self.out.acc_axis_m_s2 = 0.0

    def commit(self, tau_applied_nm: F64) -> None:
        """Tell the controller the torque actually applied (after saturation) this tick."""
        np.divide(tau_applied_nm, self.mbar, self._tau_prev_scaled)  # the filter's form

    def compute(
        self,
        q: F64,
        qd: F64,
        s_d_m: float,
        sd_d_m_s: float,
        sdd_d_m_s2: float,
        f_axis_n: float,
        guard_accel: F64 | None = None,
        force_world_n: F64 | None = None,
        torque_world_nm: F64 | None = None,
    ) -> ControlOutput:
        """One control tick: :meth:`prepare` then :meth:`finish`.

        Args:
            q: joint positions (7,) [rad].
            qd: joint velocities (7,) [rad/s].
            s_d_m: reference position along the task axis [m].
            sd_d_m_s: reference velocity [m/s].
            sdd_d_m_s2: reference acceleration [m/s²].
            f_axis_n: external force along the task axis fed to the impedance [N] (0 = stiff).
            guard_accel: extra joint accelerations from the safety layer (7,) [rad/s²], or None.
            force_world_n: measured external force on the grip (3,) [N]; only the model-based
                branch (TDE off) needs it, to cancel it with −Jᵀ F (seed 003 eq. 3's last term).
            torque_world_nm: measured external torque (3,) [N·m], likewise.

        Returns:
            The controller's output (torques before saturation and the task-space errors).
        """
        self.prepare(q, qd, guard_accel)
        return self.finish(s_d_m, sd_d_m_s, sdd_d_m_s2, f_axis_n, force_world_n, torque_world_nm)

    def prepare(self, q: F64, qd: F64, guard_accel: F64 | None = None) -> None:
        """The part of a tick that depends on the joint state only (not on the reference).

        Kinematics, the posture pull, the factorised J Jᵀ + λ²I, the TDE filters and every
        task-space term but the axis acceleration. A loop can run it before the tick's input
        arrives; :meth:`finish` must follow, with the same (q, q̇) still current.

        Args:
            q: joint positions (7,) [rad].
            qd: joint velocities (7,) [rad/s].
            guard_accel: extra joint accelerations from the safety layer (7,) [rad/s²], or None.
        """
        pos, rot, jac, drift = self.dyn.grip_state(q, qd)
        # q̈(t−L) by backward difference, in the filters' form −q̈ = (q̇_prev − q̇)/dt; then q̇
        # becomes q̇_prev. (Ufuncs with a positional out: the keyword costs a parse per call.)
        qdd_meas_neg = np.subtract(self._qd_prev, qd, self._qdd_meas_neg)
        qdd_meas_neg /= self._dt_arr
        self._qd_prev[:] = qd
        # Null-space posture pull plus the safety layer's joint guard:
        # q̈₀ = k_p,n (q_home − q) − k_v,n q̇ + q̈_guard
        np.subtract(self.q_home, q, self._home_err)
        qdd0 = self._qdd0
        mujoco.mju_mulMatTVec(qdd0, self._rows_null, self._null_gains)
        if guard_accel is not None:
            qdd0 += guard_accel
        # [v; ω] = J q̇, J Jᵀ and J q̈₀ in one product, rows[1:9] Jᵀ (layout in __init__).
        jac_rows = self._jac_rows
        jac_rows[:] = jac
        mujoco.mju_mulMatMatT(self._products, self._rows_jac_in, jac_rows)
        vx, vy, vz, wx, wy, wz = self._twist.tolist()
        j0, j1, j2, j3, j4, j5 = self._jqdd0.tolist()
        d0, d1, d2, d3, d4, d5 = drift.tolist()  # J̇q̇
        # log(R R_refᵀ)
        rot_err = self._rot_err
        mujoco.mju_mulMatMatT(rot_err, rot, self._rot_ref)
        rx, ry, rz = pin.log3(rot_err).tolist()
        # The task-line algebra on 3-vectors, in floats (a: axis, o: origin, p: grip).
        ax, ay, az = self._axis_xyz
        ox, oy, oz = self._origin_xyz
        px, py, pz = pos.tolist()
        ex, ey, ez = px - ox, py - oy, pz - oz  # e_p = p − o
        s = ax * ex + ay * ey + az * ez  # s = a·e_p
        sd = ax * vx + ay * vy + az * vz  # ṡ = a·v
        epx, epy, epz = ex - s * ax, ey - s * ay, ez - s * az  # e_⊥ = e_p − s a
        vpx, vpy, vpz = vx - sd * ax, vy - sd * ay, vz - sd * az  # v_⊥ = v − ṡ a
        kvp, kpp, kvr, kpr = self._kv_perp, self._kp_perp, self._kv_rot, self._kp_rot
        # ẍ_cmd − J̇q̇ − J q̈₀ = ẍ_a [a; 0] + c, with everything but the axis term in c:
        # c = [−k_v,⊥ v_⊥ − k_p,⊥ e_⊥; −k_v,r ω − k_p,r r] − J̇q̇ − J q̈₀ (finish adds ẍ_a a).
        self._c_lin = (
            -kvp * vpx - kpp * epx - d0 - j0,
            -kvp * vpy - kpp * epy - d1 - j1,
            -kvp * vpz - kpp * epz - d2 - j2,
        )
        self._c_rot = (
            -kvr * wx - kpr * rx - d3 - j3,
            -kvr * wy - kpr * ry - d4 - j4,
            -kvr * wz - kpr * rz - d5 - j5,
        )
        self._s, self._sd = s, sd
        self._off_axis = math.sqrt(epx * epx + epy * epy + epz * epz)  # |e_⊥|
        self._rot_norm = math.sqrt(rx * rx + ry * ry + rz * rz)  # |r|
        # J Jᵀ + λ²I, factorised in place by Cholesky (MuJoCo's C routine: no allocation).
        jjt = self._jjt
        jjt += self._eye6
        mujoco.mju_cholFactor(jjt, 0.0)
        # Low-pass q̈(t−L) and τ(t−L) together (in the form [−q̈; τ / M̄], the same filter):
        # [q̈_f; τ_f] += α ([q̈(t−L); τ(t−L)] − [q̈_f; τ_f])
        step = np.subtract(self._filt_in, self._filt, self._filt_step)
        step *= self._alpha_arr
        self._filt += step
        if not self.tde_enabled:
            self._q_model, self._qd_model = q, qd  # for the model terms in finish

    def finish(
        self,
        s_d_m: float,
        sd_d_m_s: float,
        sdd_d_m_s2: float,
        f_axis_n: float,
        force_world_n: F64 | None = None,
        torque_world_nm: F64 | None = None,
    ) -> ControlOutput:
        """The rest of the tick :meth:`prepare` began: the reference's part, and the torque.

        Args:
            s_d_m: reference position along the task axis [m].
            sd_d_m_s: reference velocity [m/s].
            sdd_d_m_s2: reference acceleration [m/s²].
            f_axis_n: external force along the task axis fed to the impedance [N] (0 = stiff).
            force_world_n: measured external force on the grip (3,) [N] (TDE off only).
            torque_world_nm: measured external torque (3,) [N·m] (TDE off only).

        Returns:
            The controller's output (torques before saturation and the task-space errors).
        """
        s, sd = self._s, self._sd
        e_s = s - s_d_m
        acc_s = sdd_d_m_s2 + (-self._bd * (sd - sd_d_m_s) - self._kd * e_s + f_axis_n) / self._md
        ax, ay, az = self._axis_xyz
        c0, c1, c2 = self._c_lin
        c3, c4, c5 = self._c_rot
        acc = self._acc
        acc[:] = (acc_s * ax + c0, acc_s * ay + c1, acc_s * az + c2, c3, c4, c5)
        # (J Jᵀ + λ²I) y = acc, with the factor prepare made.
        mujoco.mju_cholSolve(self._y, self._jjt, acc)
        out = self.out
        tau = out.tau_nm
        if self.tde_enabled:
            # τ = M̄ (u − q̈_f) + τ_f = M̄ ∘ ([y; 1; 1; 1] · [J; q̈₀; −q̈_f; τ_f / M̄])
            mujoco.mju_mulMatTVec(tau, self._rows_tde, self._y9)
            tau *= self.mbar
        else:
            # τ = M̂(q) u + ĥ(q, q̇) − Jᵀ F_ext, u = Jᵀ y + q̈₀ = [y; 1] · rows[2:9]
            q, qd = self._q_model, self._qd_model
            u = self._u
            mujoco.mju_mulMatTVec(u, self._rows_u, self._y1)
            jac = self._jac_rows
            tau_model = self.dyn.mass_matrix(q) @ u + self.dyn.nonlinear_effects(q, qd)
            if force_world_n is not None:
                tau_model -= jac[:3].T @ force_world_n
            if torque_world_nm is not None:
                tau_model -= jac[3:].T @ torque_world_nm
            tau[:] = tau_model
        out.s_m = s
        out.sd_m_s = sd
        out.error_m = e_s
        out.off_axis_error_m = self._off_axis
        out.rotation_error_rad = self._rot_norm
        out.acc_axis_m_s2 = acc_s
        return out
