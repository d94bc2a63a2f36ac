"""RehabSim's cached views and fused wrench reading against MjData read directly."""

import mujoco
import numpy as np

from telerehab.config.slave import SimConfig, SlaveConfig
from telerehab.robot.rehab_sim import RehabSim


def _plain_wrench(sim: RehabSim) -> tuple[np.ndarray, np.ndarray]:
    """−R f_s − m_ee g and −R t_s, read from MjData as written in the docstring."""
    d = sim.data
    rot = d.site_xmat[sim.ft_site].reshape(3, 3)
    f_s = d.sensordata[sim._force_adr : sim._force_adr + 3]
    t_s = d.sensordata[sim._torque_adr : sim._torque_adr + 3]
    return -(rot @ f_s) - sim.ee_mass_kg * sim.model.opt.gravity, -(rot @ t_s)


def test_wrench_matches_the_plain_formula_on_random_states(rng: np.random.Generator) -> None:
    for cfg in (SlaveConfig(), SlaveConfig(sim=SimConfig(scene="sia5f"))):
        sim = RehabSim(cfg)
        buf = np.zeros((2, 3))
        for _ in range(30):
            sim.reset()
            sim.data.qvel[sim._v_slice] = rng.normal(0.0, 0.5, 7)
            sim.set_hand_force(rng.normal(0.0, 20.0, 3))
            for _ in range(3):
                sim.set_torque(sim.data.qfrc_bias[:7] + rng.normal(0.0, 5.0, 7))
                sim.step()
            f_want, t_want = _plain_wrench(sim)
            for f, t in (sim.wrist_wrench_world(), sim.wrist_wrench_world(buf)):
                scale = max(float(np.abs(f_want).max()), 1.0)
                np.testing.assert_allclose(f, f_want, rtol=1e-12, atol=1e-12 * scale)
                np.testing.assert_allclose(t, t_want, rtol=1e-12, atol=1e-12 * scale)
            f, t = sim.wrist_wrench_world(buf)
            assert np.shares_memory(f, buf) and np.shares_memory(t, buf)


def test_views_follow_the_data_through_reset_and_steps(rng: np.random.Generator) -> None:
    sim = RehabSim(SlaveConfig())
    d = sim.data
    for _ in range(3):
        tau = rng.normal(0.0, 5.0, 7) + d.qfrc_bias[:7]
        sim.set_torque(tau)
        np.testing.assert_array_equal(d.ctrl[:7], tau)
        hand = rng.normal(0.0, 10.0, 3)
        sim.set_hand_force(hand)
        for _ in range(20):
            sim.step()
        np.testing.assert_array_equal(d.xfrc_applied[sim.ee_body, :3], hand)
        # The patient's pull along the opening axis, from the drawer position before the step.
        np.testing.assert_array_equal(
            d.xfrc_applied[sim.drawer_body, :3], sim.patient_force_n * sim.opening_axis_world
        )
        np.testing.assert_array_equal(sim.q_rad, d.qpos[sim._q_slice])
        np.testing.assert_array_equal(sim.qd_rad_s, d.qvel[sim._v_slice])
        assert sim.drawer_position_m == float(d.qpos[sim.drawer_qpos_adr])
        assert sim.drawer_velocity_m_s == float(d.qvel[sim.drawer_dof_adr])
        sim.reset()
        mujoco.mj_forward(sim.model, d)
        np.testing.assert_array_equal(sim.q_rad, d.qpos[sim._q_slice])
        np.testing.assert_array_equal(d.xfrc_applied[sim.ee_body, :3], 0.0)
