"""grip_state is kinematics without the wrapper object."""

import numpy as np

from telerehab.robot.rehab_sim import load_model
from telerehab.robot.robot_model import RobotDynamics, build_pinocchio_model


def test_grip_state_is_kinematics_as_a_tuple(rng: np.random.Generator) -> None:
    m = load_model("sia5f")
    dyn = RobotDynamics(build_pinocchio_model(m))
    for _ in range(20):
        q = rng.uniform(*m.jnt_range.T)
        qd = rng.normal(0.0, 1.0, 7)
        kin = dyn.kinematics(q, qd)
        fields = (kin.position_world_m, kin.rotation_world, kin.J_world_grip, kin.Jdot_qd_world)
        fields = tuple(np.array(f) for f in fields)  # kinematics' arrays may be reused
        for got, want in zip(dyn.grip_state(q, qd), fields, strict=True):
            np.testing.assert_array_equal(got, want)
