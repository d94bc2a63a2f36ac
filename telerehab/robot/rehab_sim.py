"""The simulated rehabilitation cell: MuJoCo SIA5F, drawer, patient spring, therapist's hand."""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import NDArray

from telerehab.config.slave import SlaveConfig
from telerehab.errors import SceneError
from telerehab.robot.scenes import ROBOT_JOINTS, scene_path

F64 = NDArray[np.float64]


def load_model(scene: str) -> mujoco.MjModel:
    """Compile a named scene.

    Raises:
        SceneError: naming the file and MuJoCo's complaint.
    """
    path = scene_path(scene)
    try:
        return mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:
        raise SceneError(f"{path}: MuJoCo could not compile it: {exc}") from None


def mujoco_warnings(data: mujoco.MjData) -> dict[str, int]:
    """MuJoCo warnings raised so far in ``data``, by name (empty when there were none)."""
    warnings = enumerate(data.warning)
    return {mujoco.mjtWarning(i).name: int(w.number) for i, w in warnings if w.number}


class RehabSim:
    """One MuJoCo simulation of the cell, stepped once per control tick.

    The robot's seven motors take joint torques; the therapist's hand (RMKT) pushes on the
    end-effector body ``ee`` (beyond the wrist sensor); the patient's spring pulls the drawer front.
    Signals are read through properties that return views or fresh small arrays (see each).
    """

    def __init__(self, cfg: SlaveConfig) -> None:
        self.cfg = cfg
        self.model = load_model(cfg.sim.scene)
        m = self.model
        m.opt.timestep = cfg.sim.timestep_s
        self.data = mujoco.MjData(m)
        try:
            self.joint_ids = np.array([m.joint(n).id for n in ROBOT_JOINTS])
        except KeyError as exc:
            raise SceneError(f"scene {cfg.sim.scene!r} lacks a robot joint: {exc}") from None
        self.qpos_adr = m.jnt_qposadr[self.joint_ids].copy()
        self.dof_adr = m.jnt_dofadr[self.joint_ids].copy()
        if not (np.all(np.diff(self.qpos_adr) == 1) and np.all(np.diff(self.dof_adr) == 1)):
            raise SceneError("robot joints must be consecutive in qpos and qvel")
        self._q_slice = slice(int(self.qpos_adr[0]), int(self.qpos_adr[0]) + 7)
        self._v_slice = slice(int(self.dof_adr[0]), int(self.dof_adr[0]) + 7)
        self.ee_body = m.body("ee").id
        self.ee_mass_kg = float(m.body_subtreemass[self.ee_body])
        self.ft_site = m.site("ft_sensor").id
        self.grip_site = m.site("grip").id
        self._force_adr = int(m.sensor_adr[m.sensor("wrist_force").id])
        self._torque_adr = int(m.sensor_adr[m.sensor("wrist_torque").id])
        if self._torque_adr != self._force_adr + 3:
            raise SceneError("sensor 'wrist_torque' must follow 'wrist_force' in sensordata")
        self.has_drawer = cfg.sim.scene == "rehab_drawer"
        self.patient_force_n = 0.0
        self.hand_force_world_n = np.zeros(3)
        if self.has_drawer:
            j = m.joint("drawer/drawer_slide")
            self.drawer_qpos_adr = int(j.qposadr[0])
            self.drawer_dof_adr = int(j.dofadr[0])
            self.drawer_body = m.body("drawer/drawer").id
            self.drawer_travel_m = float(j.range[1] - j.range[0])
            self._drawer_joint_id = int(j.id)
            # Opening direction in the world: the slide axis rotated by its body's frame.
            mujoco.mj_kinematics(m, self.data)
            self.opening_axis_world = (
                self.data.xmat[self.drawer_body].reshape(3, 3) @ m.jnt_axis[j.id]
            ).copy()
            dof = self.drawer_dof_adr
            m.dof_frictionloss[dof] = cfg.drawer.coulomb_friction_n
            m.dof_damping[dof] = cfg.drawer.viscous_damping_n_s_m
            m.jnt_stiffness[j.id] = cfg.drawer.closing_spring_n_m
            if cfg.drawer.blocked_at_m > 0.0:
                # An obstacle: the slide's upper limit moves in (same stiff limit constraint).
                m.jnt_range[j.id, 1] = min(float(m.jnt_range[j.id, 1]), cfg.drawer.blocked_at_m)
            m.qpos_spring[self.drawer_qpos_adr] = 0.0
            self.weld_id = m.equality("ee_to_handle").id
        else:
            self.opening_axis_world = np.array([-1.0, 0.0, 0.0])
            self.drawer_travel_m = 0.0
        self._gravity = m.opt.gravity.copy()
        # Views into MjData's buffers, taken once (they live as long as ``data``): per tick,
        # attribute lookups and slicing would cost more than the arithmetic itself.
        d = self.data
        self._q_view: F64 = d.qpos[self._q_slice]
        self._qd_view: F64 = d.qvel[self._v_slice]
        self._qpos_view: F64 = d.qpos
        self._qvel_view: F64 = d.qvel
        self._ctrl_view: F64 = d.ctrl[:7]
        self._ee_xfrc_view: F64 = d.xfrc_applied[self.ee_body, :3]
        if self.has_drawer:
            self._drawer_xfrc_view: F64 = d.xfrc_applied[self.drawer_body, :3]
        # [force; torque] of the wrist sensor and its site's orientation, (2, 3) and (3, 3).
        fa = self._force_adr
        self._wrench_sensor_view: F64 = d.sensordata[fa : fa + 6].reshape(2, 3)
        self._ft_rot_t_view: F64 = d.site_xmat[self.ft_site].reshape(3, 3).T
        # −[m_ee g; 0], the payload compensation of the reading, (2, 3) [N; N·m].
        self._minus_weight = np.vstack([-self.ee_mass_kg * self._gravity, np.zeros(3)])
        self._axis_xyz = tuple(float(c) for c in self.opening_axis_world)
        self.reset()

    def reset(self) -> None:
        """Reset to the ``home`` keyframe: robot at the closed drawer's handle, at rest."""
        m, d = self.model, self.data
        self._step_begun = False
        mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
        if self.has_drawer:
            d.eq_active[self.weld_id] = 1 if self.cfg.sim.drawer_attached else 0
        self.patient_force_n = 0.0
        self.hand_force_world_n[:] = 0.0
        # Before the controller's first tick the arm is held at rest (as by its brakes): the
        # motors carry gravity, so the first wrist reading is not that of a falling arm.
        mujoco.mj_forward(m, d)
        d.ctrl[:7] = d.qfrc_bias[self._v_slice]
        mujoco.mj_forward(m, d)

    # ----------------------------------------------------------------------------- inputs
    def set_torque(self, tau_nm: F64) -> None:
        """Joint torques for the next step, shape (7,), in [N·m] (already saturated)."""
        self._ctrl_view[:] = tau_nm

    def set_hand_force(self, force_world_n: F64) -> None:
        """The therapist's hand force on the end-effector handle, world frame, shape (3,) [N]."""
        self.hand_force_world_n[:] = force_world_n

    def begin_step(self) -> None:
        """Run the part of the next step that depends on the state only (MuJoCo's ``mj_step1``).

        Positions and velocities: kinematics, collisions, constraints, the position and velocity
        sensors. Inputs (torques, forces) may be set after it; :meth:`step` then finishes with
        ``mj_step2``, which gives exactly what one ``mj_step`` gives. A loop can so do half the
        physics before its next command arrives. Between the two, MuJoCo's data is half-updated
        (the kinematics are the new state's, the force readings still the last step's): read
        the wrist sensor before calling this.
        """
        mujoco.mj_step1(self.model, self.data)
        self._step_begun = True

    def step(self) -> None:
        """Advance one timestep with the patient's spring force computed at the current state."""
        self._ee_xfrc_view[:] = self.hand_force_world_n
        if self.has_drawer:
            p = self.cfg.patient
            if p.enabled:
                x = self._qpos_view.item(self.drawer_qpos_adr)
                self.patient_force_n = p.stiffness_n_m * (p.rest_position_m - x) + p.active_effort_n
            else:
                self.patient_force_n = 0.0
            # f_patient · a_open, as three floats (cheaper than a numpy product on a 3-vector).
            f = self.patient_force_n
            ax, ay, az = self._axis_xyz
            self._drawer_xfrc_view[:] = (f * ax, f * ay, f * az)
        if self._step_begun:
            self._step_begun = False
            mujoco.mj_step2(self.model, self.data)
        else:
            mujoco.mj_step(self.model, self.data)

    # ----------------------------------------------------------------------------- outputs
    @property
    def time_s(self) -> float:
        """Simulated time in [s]."""
        return float(self.data.time)

    @property
    def q_rad(self) -> F64:
        """Joint positions, shape (7,) [rad] (a view: copy before keeping)."""
        return self._q_view

    @property
    def qd_rad_s(self) -> F64:
        """Joint velocities, shape (7,) [rad/s] (a view: copy before keeping)."""
        return self._qd_view

    @property
    def drawer_position_m(self) -> float:
        """Drawer opening in [m] (0 closed)."""
        return self._qpos_view.item(self.drawer_qpos_adr) if self.has_drawer else 0.0

    @property
    def drawer_velocity_m_s(self) -> float:
        """Drawer opening speed in [m/s]."""
        return self._qvel_view.item(self.drawer_dof_adr) if self.has_drawer else 0.0

    @property
    def grip_position_world_m(self) -> F64:
        """The true grip point in the world, shape (3,) [m] (a view)."""
        pos: F64 = self.data.site_xpos[self.grip_site]
        return pos

    def wrist_wrench_world(self, out: F64 | None = None) -> tuple[F64, F64]:
        """External force and torque on the end-effector as the wrist sensor measures them.

        The reading is rotated to the world and the end-effector's own weight is removed (the
        payload compensation a real F/T sensor is set up with); the end-effector's inertial
        reaction stays in, as on a real sensor.

        Args:
            out: optional (2, 3) buffer to write [force; torque] into (no allocation); the
                returned arrays are then views of its rows.

        Returns:
            (force_world_n (3,), torque_world_nm (3,)): what the environment (hand, drawer) applies
            to the end-effector, in the world frame.
        """
        w = np.empty((2, 3)) if out is None else out
        # [f; t]_world = −[R f_s; R t_s] − [m_ee g; 0]: rows of [f_s; t_s] Rᵀ, in two calls.
        np.matmul(self._wrench_sensor_view, self._ft_rot_t_view, w)  # out positional: no
        np.subtract(self._minus_weight, w, w)  # keyword to parse, a call a tick
        return w[0], w[1]

    def drawer_end_stop_force_n(self) -> float:
        """Force the drawer's travel limits press on it now, in [N] (0 away from the stops).

        The sum of MuJoCo's joint-limit constraint forces on the slide joint, from the last step
        (positive magnitudes: whichever stop, open or closed, is touched). Cheap but not free:
        for summaries and checks, not for every tick.
        """
        if not self.has_drawer:
            return 0.0
        d = self.data
        n = d.nefc
        if n == 0:
            return 0.0
        mask = (d.efc_type[:n] == mujoco.mjtConstraint.mjCNSTR_LIMIT_JOINT) & (
            d.efc_id[:n] == self._drawer_joint_id
        )
        return float(np.abs(d.efc_force[:n][mask]).sum())

    def warnings(self) -> dict[str, int]:
        """MuJoCo warnings raised so far, by name (empty when there were none)."""
        return mujoco_warnings(self.data)
