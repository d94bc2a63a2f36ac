"""The controller's Pinocchio model of the SIA5F, built from the compiled robot MJCF.

The model is built joint by joint from MuJoCo's compiled body frames, joint axes and inertials
(`sia5f.xml`), so the two can only differ where we make them differ on purpose: the configured
model error (mass and inertia scaling, armature left out) and friction, which the model never has.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from telerehab.config.slave import ModelErrorConfig
from telerehab.errors import ModelMismatchError
from telerehab.robot.scenes import ROBOT_JOINTS

F64 = NDArray[np.float64]
GRIP_FRAME = "grip"


def _se3(pos: F64, quat_wxyz: F64) -> pin.SE3:
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, quat_wxyz)
    return pin.SE3(rot.reshape(3, 3), np.asarray(pos, dtype=float))


def build_pinocchio_model(
    mj_model: mujoco.MjModel, error: ModelErrorConfig | None = None
) -> pin.Model:
    """Build the robot's Pinocchio model from a compiled MuJoCo model that contains the SIA5F.

    Args:
        mj_model: any compiled scene with the seven SIA5F joints and the ``ee``/``grip`` elements.
        error: deliberate model error; None means exact.

    Returns:
        A Pinocchio model with 7 revolute joints named as in MuJoCo, the ``ee`` body's inertia
        merged into ``link_t`` and a ``grip`` frame at the grip site.

    Raises:
        ModelMismatchError: if the MuJoCo model's robot is not the expected serial chain.
    """
    err = error or ModelErrorConfig()
    m = mj_model
    model = pin.Model()
    model.name = "motoman_sia5f"
    parent_joint = 0
    prev_body = -1
    for name in ROBOT_JOINTS:
        j = m.joint(name)
        body = int(j.bodyid[0])
        if prev_body >= 0 and int(m.body_parentid[body]) != prev_body:
            raise ModelMismatchError(f"joint {name} does not follow the previous joint's body")
        if np.any(m.jnt_pos[j.id] != 0.0):
            raise ModelMismatchError(f"joint {name} is offset from its body frame")
        if prev_body < 0:
            # Everything above the first jointed body is fixed: compose it into the placement.
            placement = pin.SE3.Identity()
            chain = []
            b = body
            while b != 0:
                chain.append(b)
                b = int(m.body_parentid[b])
            for b in reversed(chain):
                placement = placement * _se3(m.body_pos[b], m.body_quat[b])
        else:
            placement = _se3(m.body_pos[body], m.body_quat[body])
        axis = np.asarray(m.jnt_axis[j.id], dtype=float)
        joint_model = pin.JointModelRevoluteUnaligned(axis)
        jid = model.addJoint(parent_joint, joint_model, placement, name)
        lo, hi = m.jnt_range[j.id]
        model.lowerPositionLimit[jid - 1] = lo
        model.upperPositionLimit[jid - 1] = hi
        model.appendBodyToJoint(jid, _body_inertia(m, body, err), pin.SE3.Identity())
        parent_joint = jid
        prev_body = body
    ee = m.body("ee").id
    if int(m.body_parentid[ee]) != prev_body:
        raise ModelMismatchError("body 'ee' must be the child of the last jointed body")
    ee_placement = _se3(m.body_pos[ee], m.body_quat[ee])
    model.appendBodyToJoint(parent_joint, _body_inertia(m, ee, err), ee_placement)
    grip = m.site("grip").id
    if int(m.site_bodyid[grip]) != ee:
        raise ModelMismatchError("site 'grip' must be on body 'ee'")
    grip_placement = ee_placement * _se3(m.site_pos[grip], m.site_quat[grip])
    model.addFrame(
        pin.Frame(GRIP_FRAME, parent_joint, 0, grip_placement, pin.FrameType.OP_FRAME)
    )
    dof = m.jnt_dofadr[[m.joint(n).id for n in ROBOT_JOINTS]]
    model.armature = (
        np.asarray(m.dof_armature[dof], dtype=float) if err.include_armature else np.zeros(7)
    )
    model.gravity = pin.Motion(np.asarray(m.opt.gravity, dtype=float), np.zeros(3))
    return model


def _body_inertia(m: mujoco.MjModel, body: int, err: ModelErrorConfig) -> pin.Inertia:
    """A MuJoCo body's spatial inertia in its own frame, with the configured error applied."""
    mass = float(m.body_mass[body]) * err.mass_scale
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, m.body_iquat[body])
    r = rot.reshape(3, 3)
    inertia_com = r @ np.diag(m.body_inertia[body]) @ r.T * err.inertia_scale
    return pin.Inertia(mass, np.asarray(m.body_ipos[body], dtype=float), inertia_com)


@dataclass(frozen=True, slots=True)
class Kinematics:
    """The grip frame's state at one instant (world-aligned).

    Attributes:
        position_world_m: grip position, shape (3,) [m].
        rotation_world: grip orientation, shape (3, 3).
        J_world_grip: 6×7 Jacobian, rows [linear; angular], LOCAL_WORLD_ALIGNED.
        Jdot_qd_world: J̇q̇, shape (6,), the drift acceleration [m/s², rad/s²].
    """

    position_world_m: F64
    rotation_world: F64
    J_world_grip: F64
    Jdot_qd_world: F64


class RobotDynamics:
    """Pinocchio computations the controller needs each tick (J, J̇q̇, pose; M and h when asked)."""

    def __init__(self, model: pin.Model) -> None:
        self.model = model
        self.data = model.createData()
        self.frame_id = model.getFrameId(GRIP_FRAME)
        self._zero = np.zeros(model.nv)
        self._ref = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

    def kinematics(self, q: F64, qd: F64) -> Kinematics:
        """Grip pose, Jacobian and drift acceleration at (q, q̇).

        Args:
            q: joint positions, shape (7,) [rad].
            qd: joint velocities, shape (7,) [rad/s].
        """
        return Kinematics(*self.grip_state(q, qd))

    def grip_state(self, q: F64, qd: F64) -> tuple[F64, F64, F64, F64]:
        """What `kinematics` returns, as a plain tuple (the control loop's cheaper form).

        Args:
            q: joint positions, shape (7,) [rad].
            qd: joint velocities, shape (7,) [rad/s].

        Returns:
            (position_world_m (3,), rotation_world (3, 3), J_world_grip (6, 7),
            Jdot_qd_world (6,)), as in `Kinematics`.
        """
        m, d, frame = self.model, self.data, self.frame_id
        pin.forwardKinematics(m, d, q, qd, self._zero)
        pin.computeJointJacobians(m, d)
        placement = pin.updateFramePlacement(m, d, frame)
        jac: F64 = pin.getFrameJacobian(m, d, frame, self._ref)
        drift: F64 = pin.getFrameClassicalAcceleration(m, d, frame, self._ref).vector
        return placement.translation, placement.rotation, jac, drift

    def mass_matrix(self, q: F64) -> F64:
        """Joint-space inertia M(q) including armature, shape (7, 7) [kg·m²]."""
        mass: F64 = pin.crba(self.model, self.data, q)
        mass = np.triu(mass) + np.triu(mass, 1).T
        return mass

    def nonlinear_effects(self, q: F64, qd: F64) -> F64:
        """C(q, q̇)q̇ + g(q), shape (7,) [N·m] (no friction, no damping, as MuJoCo's qfrc_bias)."""
        out: F64 = pin.nonLinearEffects(self.model, self.data, q, qd)
        return out

    def gravity(self, q: F64) -> F64:
        """g(q), shape (7,) [N·m]."""
        out: F64 = pin.computeGeneralizedGravity(self.model, self.data, q)
        return out
