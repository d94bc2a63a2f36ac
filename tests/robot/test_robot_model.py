import mujoco
import numpy as np
import pytest

from telerehab.config.slave import ModelErrorConfig
from telerehab.robot.rehab_sim import load_model
from telerehab.robot.robot_model import RobotDynamics, build_pinocchio_model
from telerehab.robot.scenes import ROBOT_JOINTS


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-12))


def test_pinocchio_matches_mujoco_on_100_random_states(rng: np.random.Generator) -> None:
    m = load_model("sia5f")
    d = mujoco.MjData(m)
    dyn = RobotDynamics(build_pinocchio_model(m))
    assert dyn.model.nq == 7 and dyn.model.nv == 7
    assert tuple(dyn.model.names[1:]) == ROBOT_JOINTS
    lo, hi = m.jnt_range.T
    mass_mj = np.zeros((7, 7))
    jp, jr = np.zeros((3, 7)), np.zeros((3, 7))
    jdp, jdr = np.zeros((3, 7)), np.zeros((3, 7))
    for _ in range(100):
        q = rng.uniform(lo, hi)
        v = rng.normal(0.0, 1.5, 7)
        d.qpos[:], d.qvel[:] = q, v
        mujoco.mj_forward(m, d)
        mujoco.mj_fullM(m, d, mass_mj)
        sid = m.site("grip").id
        mujoco.mj_jacSite(m, d, jp, jr, sid)
        mujoco.mj_jacDot(m, d, jdp, jdr, d.site_xpos[sid], m.site_bodyid[sid])
        kin = dyn.kinematics(q, v)
        assert _rel(dyn.mass_matrix(q), mass_mj) < 1e-6
        assert _rel(dyn.nonlinear_effects(q, v), d.qfrc_bias[:7]) < 1e-6
        assert _rel(kin.J_world_grip, np.vstack([jp, jr])) < 1e-6
        assert _rel(kin.position_world_m, d.site_xpos[sid]) < 1e-9
        assert _rel(kin.rotation_world, d.site_xmat[sid].reshape(3, 3)) < 1e-9
        # J̇q̇ against MuJoCo's Jacobian time derivative of the grip point.
        np.testing.assert_allclose(kin.Jdot_qd_world[:3], jdp @ v, rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(kin.Jdot_qd_world[3:], jdr @ v, rtol=1e-6, atol=1e-9)


def test_model_error_scales_masses_and_drops_armature() -> None:
    m = load_model("sia5f")
    exact = RobotDynamics(build_pinocchio_model(m))
    err = RobotDynamics(
        build_pinocchio_model(m, ModelErrorConfig(mass_scale=1.3, include_armature=False))
    )
    q = np.zeros(7)
    np.testing.assert_allclose(err.gravity(q), 1.3 * exact.gravity(q), rtol=1e-12, atol=1e-12)
    assert np.all(err.model.armature == 0.0)
    assert np.all(np.diag(err.mass_matrix(q)) < np.diag(exact.mass_matrix(q)) * 1.3 + 1e-12)


@pytest.mark.parametrize("scene", ["sia5f", "rehab_drawer"])
def test_model_builds_from_either_scene(scene: str) -> None:
    dyn = RobotDynamics(build_pinocchio_model(load_model(scene)))
    assert dyn.model.njoints == 8
