"""The patient-side station: simulated cell, controller model, TDE impedance, safety; one tick."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from telerehab.config.slave import SlaveConfig
from telerehab.errors import SceneError
from telerehab.robot.bounds import check_tde_bound, default_mbar
from telerehab.robot.rehab_sim import RehabSim
from telerehab.robot.robot_model import RobotDynamics, build_pinocchio_model
from telerehab.robot.safety import SafetyLayer
from telerehab.robot.tde_impedance import TaskFrame, TDEImpedanceController

F64 = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class StationState:
    """The slave's state after one tick, as recorded (the applied, post-limit values).

    Attributes:
        time_s: simulated time [s].
        s_m: grip position along the task axis, from the controller's model [m].
        sd_m_s: grip velocity along the task axis [m/s].
        s_ref_m: applied reference position [m].
        sd_ref_m_s: applied reference velocity [m/s].
        force_n: measured interaction force along the task axis [N].
        drawer_m: drawer opening [m].
        error_m: tracking error s − s_ref [m].
        off_axis_m: distance of the grip from the task line [m].
        rotation_error_rad: orientation error [rad].
        limits_active: whether any safety limit acted this tick.
    """

    time_s: float
    s_m: float
    sd_m_s: float
    s_ref_m: float
    sd_ref_m_s: float
    force_n: float
    drawer_m: float
    error_m: float
    off_axis_m: float
    rotation_error_rad: float
    limits_active: bool


# StationState(...) without the frozen dataclass's __init__: that one assigns each field through
# object.__setattr__ (its own __setattr__ refuses); the slots' descriptors set them for half the
# cost. The object is the same: a frozen, hashable StationState equal to StationState(...).
_new_object = object.__new__
(
    _set_time,
    _set_s,
    _set_sd,
    _set_s_ref,
    _set_sd_ref,
    _set_force,
    _set_drawer,
    _set_error,
    _set_off_axis,
    _set_rotation,
    _set_limits,
) = (getattr(StationState, field.name).__set__ for field in dataclasses.fields(StationState))


def _station_state(
    time_s: float,
    s_m: float,
    sd_m_s: float,
    s_ref_m: float,
    sd_ref_m_s: float,
    force_n: float,
    drawer_m: float,
    error_m: float,
    off_axis_m: float,
    rotation_error_rad: float,
    limits_active: bool,
) -> StationState:
    """``StationState(...)``, built field by field through the slot descriptors."""
    state: StationState = _new_object(StationState)
    _set_time(state, time_s)
    _set_s(state, s_m)
    _set_sd(state, sd_m_s)
    _set_s_ref(state, s_ref_m)
    _set_sd_ref(state, sd_ref_m_s)
    _set_force(state, force_n)
    _set_drawer(state, drawer_m)
    _set_error(state, error_m)
    _set_off_axis(state, off_axis_m)
    _set_rotation(state, rotation_error_rad)
    _set_limits(state, limits_active)
    return state


class SlaveStation:
    """Everything on the patient's side that runs each control tick.

    Args:
        cfg: the validated slave configuration.
        source: where ``cfg`` came from, named if its explicit TDE gain M̄ breaks the
            stability bound (checked here, where the robot's model is built).

    Raises:
        ConfigError: ``controller.tde.mbar_kg_m2`` is beyond the bound
            (:func:`~telerehab.robot.bounds.check_tde_bound`).
    """

    def __init__(self, cfg: SlaveConfig, source: str = "slave config") -> None:
        check_tde_bound(cfg, source)
        self.cfg = cfg
        self.sim = RehabSim(cfg)
        mj = self.sim.model
        self.dynamics = RobotDynamics(build_pinocchio_model(mj, cfg.model_error))
        self.dt_s = cfg.sim.timestep_s
        self.q_home = self.sim.q_rad.copy()
        kin = self.dynamics.kinematics(self.q_home, np.zeros(7))
        self.task = TaskFrame(
            origin_world_m=kin.position_world_m.copy(),
            axis_world=self.sim.opening_axis_world.copy(),
            rotation_ref_world=kin.rotation_world.copy(),
        )
        try:
            speeds = np.array(mj.numeric("max_joint_speed_rad_s").data, dtype=float)
        except KeyError:
            raise SceneError("robot model lacks the numeric 'max_joint_speed_rad_s'") from None
        ids = self.sim.joint_ids
        act_range = np.abs(mj.actuator_ctrlrange[:7, 1])
        safety_cfg = dataclasses.replace(
            cfg.safety, max_speed_m_s=cfg.safety.speed_limit_m_s(cfg.controller.mode)
        )
        self.safety = SafetyLayer(
            safety_cfg,
            self.task.origin_world_m,
            self.task.axis_world,
            (
                cfg.controller.tmkt_impedance
                if cfg.controller.mode == "tmkt"
                else cfg.controller.impedance
            ).stiffness_n_m,
            act_range,
            mj.jnt_range[ids, 0].copy(),
            mj.jnt_range[ids, 1].copy(),
            speeds,
            self.dt_s,
        )
        self.mbar_kg_m2 = default_mbar(cfg)
        self.controller = TDEImpedanceController(
            cfg.controller, self.dynamics, self.task, self.q_home, self.mbar_kg_m2, self.dt_s
        )
        self.mode = cfg.controller.mode
        # F_e is the input of the impedance in RMKT; the admittance law uses it upstream
        # instead. In TMKT ẋ_d is the input and F_e is fed too unless
        # controller.tmkt_force_input = "none" (seed 003's ẋ_d instead of F_e): the slave then
        # yields to the drawer's inertia, the patient and the end stops with K_d, which damps
        # the master–slave loop and bounds the push on a contact (docs/tmkt_ripple.md).
        self._feed_force = self.mode == "rmkt_impedance" or (
            self.mode == "tmkt" and cfg.controller.tmkt_force_input == "full"
        )
        self._tau = np.zeros(7)
        self._guard = np.zeros(7)
        self._guard_dirty = False  # whether _guard holds something from the last tick
        self._zero3 = np.zeros(3)
        # Per-tick constants and views, looked up once: the joint state (views of the
        # simulation's buffers), the wrench buffer [force; torque] (2, 3), the axis as floats.
        self._q_view = self.sim.q_rad
        self._qd_view = self.sim.qd_rad_s
        self._wrench = np.zeros((2, 3))
        self._force_world, self._torque_world = self._wrench[0], self._wrench[1]  # row views
        self._axis_xyz = tuple(self.task.axis_world.tolist())
        self._ee_mass_kg = self.sim.ee_mass_kg
        sim = self.sim
        self._data = sim.data
        self._qpos_view = sim.data.qpos
        self._drawer_adr = sim.drawer_qpos_adr if sim.has_drawer else -1
        # The wrist sensor's [f_s; t_s] and its site's orientation R (row-major), as views.
        fa = int(mj.sensor_adr[mj.sensor("wrist_force").id])
        self._ft_sensor_view = sim.data.sensordata[fa : fa + 6]
        self._ft_rot_view = sim.data.site_xmat[sim.ft_site]
        self._minus_weight_xyz = tuple((-self._ee_mass_kg * mj.opt.gravity).tolist())
        self._prepared = False
        self._prep_time_s = 0.0
        self._prep_f_axis_n = 0.0
        self._hand_zero = True
        cut_hz = cfg.controller.tmkt_command_filter_hz
        self._cmd_alpha = 1.0 - float(np.exp(-2.0 * np.pi * cut_hz * self.dt_s))
        self.reset()

    def reset(self) -> None:
        """Back to the home pose at rest, reference at the grip, controller restarted."""
        self.sim.reset()
        self.controller.reset(self.sim.q_rad, self.sim.qd_rad_s)
        self.safety.reset()
        self.s_ref_m = 0.0
        self.sd_ref_m_s = 0.0
        self._s_m = 0.0
        self._adm_x_m = 0.0
        self._adm_v_m_s = 0.0
        self.held = False
        self._v_cmd_f = 0.0
        self._prepared = False
        self._hand_zero = True

    def hold(self, on: bool) -> None:
        """Enter or leave safe hold.

        In TMKT the reference speed ramps down to zero at the safety layer's acceleration limit
        (the reference position keeps integrating, so nothing jumps) and then stays put; in the
        RMKT modes the reference stops where the grip is.
        """
        if on:
            self._v_cmd_f = 0.0
        if on and not self.held and self.mode != "tmkt":
            self.s_ref_m = self._s_m
            self.sd_ref_m_s = 0.0
        self.held = on

    def tick(
        self,
        velocity_cmd_m_s: float = 0.0,
        hand_force_world_n: F64 | None = None,
        position_cmd_m: float | None = None,
        assist_force_n: float = 0.0,
    ) -> StationState:
        """Run one control period and step the physics.

        Args:
            velocity_cmd_m_s: TMKT input: desired grip velocity along the task axis [m/s].
            hand_force_world_n: the simulated therapist's hand force on the handle (RMKT), (3,) [N].
            position_cmd_m: TMKT input: desired position along the axis [m]; when None the
                reference integrates the velocity.
            assist_force_n: a force the robot itself applies along the task axis [N] (seed 002
                reproduction): added to the measured force fed to the impedance, so the arm
                moves as if a therapist pushed with it; the wrist sensor does not see it.

        Returns:
            The applied state of this tick.
        """
        if not self._prepared:
            self.prepare()
        self._prepared = False
        sim, dt = self.sim, self.dt_s
        t, f_axis = self._prep_time_s, self._prep_f_axis_n
        sd_prev = self.sd_ref_m_s
        if self.held:
            s_ref, sd_ref = self.s_ref_m, 0.0
        elif self.mode == "tmkt":
            self._v_cmd_f += self._cmd_alpha * (velocity_cmd_m_s - self._v_cmd_f)
            sd_ref = self._v_cmd_f
            s_ref = self.s_ref_m if position_cmd_m is None else position_cmd_m
        elif self.mode == "rmkt_admittance":
            s_ref, sd_ref = self._admittance_step(f_axis)
        else:
            s_ref, sd_ref = self.s_ref_m, 0.0
        sdd_ref = (sd_ref - sd_prev) / dt
        integrate = self.mode == "tmkt" and (position_cmd_m is None or self.held)
        safety = self.safety
        s_ref, sd_ref, sdd_ref = safety.limit_reference(
            self._s_m, s_ref, sd_ref, sdd_ref, f_axis, t, integrate
        )
        if self.mode == "rmkt_admittance":
            self._adm_x_m, self._adm_v_m_s = s_ref, sd_ref
        self.s_ref_m, self.sd_ref_m_s = s_ref, sd_ref
        f_fed = f_axis + assist_force_n if self._feed_force else 0.0
        controller = self.controller
        out = controller.finish(
            s_ref, sd_ref, sdd_ref, f_fed, self._force_world, self._torque_world
        )
        tau = self._tau
        tau[:] = out.tau_nm
        safety.saturate_torque(tau, t)
        controller.commit(tau)
        sim.set_torque(tau)
        if hand_force_world_n is not None:
            sim.set_hand_force(hand_force_world_n)
            self._hand_zero = False
        elif not self._hand_zero:
            sim.set_hand_force(self._zero3)
            self._hand_zero = True
        sim.step()
        s_m = self._s_m = out.s_m
        drawer_m = 0.0 if self._drawer_adr < 0 else self._qpos_view.item(self._drawer_adr)
        # Positional, in field order (time, s, ṡ, s_ref, ṡ_ref, F, drawer, error, off-axis,
        # rotation, limits): keywords cost a fifth of the construction.
        return _station_state(
            t, s_m, out.sd_m_s, s_ref, sd_ref, f_axis, drawer_m, out.error_m,
            out.off_axis_error_m, out.rotation_error_rad, safety.monitor.any_active(),
        )

    def prepare(self) -> None:
        """Do the part of the next tick that only reads the current state, ahead of its input.

        The wrist reading, the joint guard and the controller's kinematics and filters (see
        :meth:`TDEImpedanceController.prepare`) depend on the state the last physics step left,
        not on the command: a loop may run this while it waits for the next command (lockstep
        over a network), and :meth:`tick` then does the rest. :meth:`tick` calls it itself
        when it was not called since the last step; nothing may change the simulation between
        the two.
        """
        q = self._q_view
        qd = self._qd_view
        t = self._prep_time_s = self._data.time
        # The wrist reading rotated to the world with the end-effector's weight removed,
        # [F; T] = −[R f_s; R t_s] − [m_ee g; 0] (RehabSim.wrist_wrench_world), in floats.
        r0, r1, r2, r3, r4, r5, r6, r7, r8 = self._ft_rot_view.tolist()
        f0, f1, f2, t0, t1, t2 = self._ft_sensor_view.tolist()
        wx, wy, wz = self._minus_weight_xyz
        fx = wx - (f0 * r0 + f1 * r1 + f2 * r2)
        fy = wy - (f0 * r3 + f1 * r4 + f2 * r5)
        fz = wz - (f0 * r6 + f1 * r7 + f2 * r8)
        if not self.controller.tde_enabled:  # the model-based branch cancels it with −Jᵀ F
            self._wrench[:] = (
                (fx, fy, fz),
                (-(t0 * r0 + t1 * r1 + t2 * r2), -(t0 * r3 + t1 * r4 + t2 * r5),
                 -(t0 * r6 + t1 * r7 + t2 * r8)),
            )
        # The sensor also feels the end-effector's own inertia; add back m_ee times the axis
        # acceleration commanded last tick (noise-free, unlike a differentiated measurement).
        # The reading is that of the previous physics step, driven by last tick's command.
        acc_prev = self.controller.out.acc_axis_m_s2
        ax, ay, az = self._axis_xyz
        self._prep_f_axis_n = (ax * fx + ay * fy + az * fz) + self._ee_mass_kg * acc_prev
        guard = self._guard
        if self._guard_dirty:
            guard.fill(0.0)
        # Without a crossed joint limit the guard is all zeros: the controller is given None
        # instead, which skips adding them (x + 0.0 == x).
        self._guard_dirty = self.safety.joint_guard_accel(q, qd, guard, t)
        self.controller.prepare(q, qd, guard if self._guard_dirty else None)
        self.sim.begin_step()  # after the wrist reading: it recomputes the kinematics
        self._prepared = True

    def _admittance_step(self, f_axis_n: float) -> tuple[float, float]:
        """Seed 002 eq. (1), f = Λẍ + Ψẋ + Γx, integrated semi-implicitly over one period."""
        adm = self.cfg.controller.admittance
        dt = self.dt_s
        x, v = self._adm_x_m, self._adm_v_m_s
        if adm.inertia_kg > 0.0:
            acc = (f_axis_n - adm.damping_n_s_m * v - adm.stiffness_n_m * x) / adm.inertia_kg
            v = v + acc * dt
        else:
            v = (f_axis_n - adm.stiffness_n_m * x) / adm.damping_n_s_m
        return x + v * dt, v
