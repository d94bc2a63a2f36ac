"""The simulated therapist opens the real slave's drawer in RMKT and, through the HD2, in TMKT.

The same participant (parameters, reference, noise seed) is used on both paths; only the path
differs: in RMKT the hand force acts on the robot's handle and the drawer is seen directly, in
TMKT it acts on the master handle, the slave follows the master's velocity, the master renders
the slave's force of the previous tick, and the drawer is seen one tick late (no network here).
"""

from dataclasses import dataclass

import numpy as np
import pytest

from telerehab.config.master import MasterConfig, ReplayConfig
from telerehab.config.slave import ControllerConfig, SlaveConfig
from telerehab.robot.station import SlaveStation
from telerehab.teleoperator.hd2 import HapticDevice
from telerehab.teleoperator.operators.base import Operator, OperatorView
from telerehab.teleoperator.operators.reference import ReferenceTrajectory, random_reference
from telerehab.teleoperator.operators.replay import Recording, ReplayOperator
from telerehab.teleoperator.operators.therapist import (
    SimulatedTherapist,
    sample_participant,
    sample_trial,
)
from telerehab.teleoperator.reflection import ForceReflection

TRIAL_S = 10.0
SEEDS = [0, pytest.param(1, marks=pytest.mark.slow), pytest.param(2, marks=pytest.mark.slow),
         pytest.param(3, marks=pytest.mark.slow), pytest.param(4, marks=pytest.mark.slow)]


@dataclass(frozen=True)
class Trial:
    """One closed-loop trial's signals, each shape (n,), and the device's counters."""

    time_s: np.ndarray
    drawer_m: np.ndarray
    reference_m: np.ndarray
    hand_n: np.ndarray
    rendered_n: np.ndarray
    max_hand_n: float
    saturated_ticks: int = 0

    @property
    def rms_error_m(self) -> float:
        return float(np.sqrt(np.mean((self.drawer_m - self.reference_m) ** 2)))

    def summary(self) -> str:
        return (f"final {self.drawer_m[-1]:.4f} m, RMS {1e3 * self.rms_error_m:.1f} mm, "
                f"peak hand {np.abs(self.hand_n).max():.1f} N, "
                f"peak rendered {np.abs(self.rendered_n).max():.1f} N")


def participant(seed: int, dt_s: float) -> tuple[SimulatedTherapist, ReferenceTrajectory]:
    """Participant ``seed``'s first trial, identical whichever path it is put on."""
    cfg = MasterConfig(seed=seed)
    rng = np.random.default_rng(cfg.seed)
    params = sample_participant(rng, cfg.therapist)
    reference = random_reference(rng, cfg.therapist.reference)
    trial = sample_trial(params, rng)
    return SimulatedTherapist(trial, reference, rng, dt_s), reference


def run_rmkt(seed: int, operator: Operator | None = None) -> Trial:
    station = SlaveStation(SlaveConfig(controller=ControllerConfig(mode="rmkt_impedance")))
    dt = station.dt_s
    therapist, reference = participant(seed, dt)
    hand_of: Operator = therapist if operator is None else operator
    n = int(round(TRIAL_S / dt))
    axis, push = station.task.axis_world, np.zeros(3)
    drawer, hand = np.zeros(n), np.zeros(n)
    x = v = seen = 0.0  # the robot's handle and the drawer, at rest, seen directly
    for k in range(n):
        f = hand_of.hand_force_n(OperatorView(k * dt, x, v, seen))
        np.multiply(axis, f, out=push)
        s = station.tick(hand_force_world_n=push)
        x, v, seen = s.s_m, s.sd_m_s, s.drawer_m
        drawer[k], hand[k] = s.drawer_m, f
    t = np.arange(n) * dt
    return Trial(t, drawer, reference.sample(t)[0], hand, np.zeros(n),
                 therapist.params.max_force_n)


def run_tmkt(seed: int) -> Trial:
    cfg = MasterConfig(seed=seed)
    station = SlaveStation(SlaveConfig(controller=ControllerConfig(mode="tmkt")))
    dt = station.dt_s
    therapist, reference = participant(seed, dt)
    device = HapticDevice(cfg.device, dt)
    reflection = ForceReflection(cfg.reflection, device.position_m)
    n = int(round(TRIAL_S / dt))
    drawer, hand, rendered = np.zeros(n), np.zeros(n), np.zeros(n)
    force_e = force_f = 0.0
    # The master's force filter, as MasterSide applies it (reflection.force_filter_hz).
    alpha = 1.0 - np.exp(-2.0 * np.pi * cfg.reflection.force_filter_hz * dt)
    seen: float | None = None  # nothing displayed before the first feedback
    for k in range(n):
        view = OperatorView(k * dt, reflection.to_slave_position_m(device.position_m),
                            reflection.to_slave_velocity_m_s(device.velocity_m_s), seen)
        f = therapist.hand_force_n(view)
        force_f += alpha * (force_e - force_f)
        d = device.step(f, reflection.render_n(force_f))
        s = station.tick(velocity_cmd_m_s=reflection.to_slave_velocity_m_s(d.velocity_m_s))
        force_e, seen = s.force_n, s.drawer_m
        drawer[k], hand[k], rendered[k] = s.drawer_m, f, d.rendered_force_n
    t = np.arange(n) * dt
    return Trial(t, drawer, reference.sample(t)[0], hand, rendered,
                 therapist.params.max_force_n, device.saturated_ticks)


@pytest.mark.parametrize("seed", SEEDS)
def test_rmkt_therapist_opens_the_drawer_along_the_reference(seed: int) -> None:
    trial = run_rmkt(seed)
    assert trial.drawer_m[-1] >= 0.24, trial.summary()
    assert trial.rms_error_m <= 0.015, trial.summary()
    assert np.abs(trial.hand_n).max() <= trial.max_hand_n


@pytest.mark.parametrize("seed", SEEDS)
def test_tmkt_therapist_opens_the_drawer_through_the_master(seed: int) -> None:
    trial = run_tmkt(seed)
    limit = MasterConfig().device.max_force_n
    assert trial.drawer_m[-1] >= 0.24, trial.summary()
    assert trial.rms_error_m <= 0.015, trial.summary()
    assert np.abs(trial.rendered_n).max() <= limit
    assert trial.saturated_ticks <= 0.001 * trial.time_s.size, trial.summary()
    assert np.abs(trial.hand_n).max() <= trial.max_hand_n


@pytest.mark.slow
def test_replayed_hand_force_reproduces_the_rmkt_trial() -> None:
    live = run_rmkt(0)
    recording = Recording(live.time_s, live.hand_n, "force")
    replayed = run_rmkt(0, ReplayOperator(recording, ReplayConfig(kind="force")))
    np.testing.assert_array_equal(replayed.hand_n, live.hand_n)
    np.testing.assert_allclose(replayed.drawer_m, live.drawer_m, rtol=0, atol=1e-12)
