import mujoco
import numpy as np
import pytest

from telerehab.bench.slave_checks import scene_warnings
from telerehab.config.slave import SimConfig, SlaveConfig
from telerehab.errors import SceneError
from telerehab.robot.rehab_sim import RehabSim, load_model
from telerehab.robot.scenes import SCENE_FILES, scene_path


@pytest.mark.parametrize("scene", sorted(SCENE_FILES))
def test_every_scene_compiles_and_steps_one_second_without_warnings(scene: str) -> None:
    assert scene_warnings(scene, duration_s=1.0) == {}


def test_tool0_at_zero_matches_published_kinematics() -> None:
    m = load_model("sia5f")
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(d.site("tool0").xpos, [0.500, -0.0078, 0.640], atol=1e-9)
    # references.md §1: gravity torque on joint_l at q = 0 is about -18.5 N·m for the links
    # alone; our end-effector (0.2 kg at x = 0.54 m) adds 1.06 N·m.
    assert d.qfrc_bias[1] == pytest.approx(-18.47 - 0.2 * 9.81 * 0.54, abs=0.05)


def test_link_b_inertia_is_corrected_to_satisfy_the_triangle_inequality() -> None:
    m = load_model("sia5f")
    a, b, c = m.body_inertia[m.body("link_b").id]
    assert a + b >= c and b + c >= a and a + c >= b


def test_home_keyframe_puts_the_grip_on_the_closed_drawer_handle() -> None:
    m = load_model("rehab_drawer")
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(d.site("grip").xpos, d.site("drawer/handle_grip").xpos, atol=1e-5)
    np.testing.assert_allclose(
        d.site("grip").xmat, d.site("drawer/handle_grip").xmat, atol=1e-5
    )


def test_hand_force_on_the_handle_appears_in_the_wrist_sensor() -> None:
    sim = RehabSim(SlaveConfig())
    # Hold the robot with the exact gravity torque and push for a few steps.
    push = np.array([-15.0, 4.0, 2.0])
    sim.set_hand_force(push)
    for _ in range(3):
        sim.set_torque(sim.data.qfrc_bias[:7].copy())
        sim.step()
    force, _ = sim.wrist_wrench_world()
    # The weld to the drawer carries part of it, but with the robot quasi-static the sensor
    # must see the hand's push plus what the drawer returns: check the hand's share is in.
    sim_detached = RehabSim(SlaveConfig(sim=SimConfig(drawer_attached=False)))
    sim_detached.set_hand_force(push)
    sim_detached.set_torque(sim_detached.data.qfrc_bias[:7].copy())
    sim_detached.step()
    f_det, _ = sim_detached.wrist_wrench_world()
    np.testing.assert_allclose(f_det, push, atol=1.0)
    assert np.linalg.norm(force) > 1.0


def test_drawer_parameters_come_from_the_config() -> None:
    from telerehab.config.slave import DrawerConfig

    drawer = DrawerConfig(coulomb_friction_n=7.0, closing_spring_n_m=30.0)
    sim = RehabSim(SlaveConfig(drawer=drawer))
    assert sim.model.dof_frictionloss[sim.drawer_dof_adr] == 7.0
    assert sim.model.jnt_stiffness[sim.model.joint("drawer/drawer_slide").id] == 30.0
    assert sim.drawer_travel_m == pytest.approx(0.25)


def test_patient_alone_cannot_open_the_drawer_fully() -> None:
    sim = RehabSim(SlaveConfig(sim=SimConfig(scene="rehab_drawer", drawer_attached=False)))
    # Freeze the robot away from the drawer: only the patient's spring acts on the drawer.
    for _ in range(3000):
        sim.set_torque(sim.data.qfrc_bias[:7].copy())
        sim.step()
    assert 0.01 < sim.drawer_position_m < 0.2


def test_unknown_scene_lists_the_valid_ones() -> None:
    with pytest.raises(SceneError, match="available scenes: rehab_drawer"):
        scene_path("nope")
