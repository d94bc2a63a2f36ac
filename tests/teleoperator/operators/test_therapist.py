"""The simulated therapist: delay, feedforward, impedance, noise, strength, participants, trials."""

import dataclasses
import math

import numpy as np
import pytest

from telerehab.config.master import ReferenceConfig, TherapistPopulationConfig
from telerehab.errors import ConfigError
from telerehab.teleoperator.operators.base import OperatorView
from telerehab.teleoperator.operators.reference import ReferenceTrajectory, random_reference
from telerehab.teleoperator.operators.therapist import (
    SimulatedTherapist,
    TherapistParams,
    sample_participant,
    sample_trial,
)

DT = 0.001
QUIET = TherapistParams(noise_force_fraction=0.0, noise_floor_n=0.0)


def constant(position_m: float) -> ReferenceTrajectory:
    return ReferenceTrajectory([0.0, 1.0], [position_m, position_m], [0.0, 0.0])


def run_mass(therapist: SimulatedTherapist, n: int, mass_kg: float = 5.0,
             damping_n_s_m: float = 80.0) -> np.ndarray:
    """The therapist pushing a mass–damper it sees directly (a stand-in for a handle)."""
    x = v = 0.0
    forces = np.zeros(n)
    for k in range(n):
        f = therapist.hand_force_n(OperatorView(k * DT, x, v, x))
        v += DT * (f - damping_n_s_m * v) / mass_kg
        x += DT * v
        forces[k] = f
    return forces


def test_same_seed_same_forces_other_seed_other_forces() -> None:
    ref = random_reference(np.random.default_rng(3), ReferenceConfig())
    runs = [
        run_mass(SimulatedTherapist(TherapistParams(), ref, np.random.default_rng(s), DT), 3000)
        for s in (11, 11, 12)
    ]
    np.testing.assert_array_equal(runs[0], runs[1])
    assert np.abs(runs[0] - runs[2]).max() > 0.01


def test_feedforward_and_arm_impedance_before_anything_is_seen() -> None:
    ref = ReferenceTrajectory([0.0, 2.0], [0.0, 0.2], [0.0, 0.0])
    p = QUIET
    th = SimulatedTherapist(p, ref, np.random.default_rng(0), DT)
    for t, x, v in ((0.5, 0.01, 0.02), (1.0, 0.05, 0.1), (1.9, 0.19, 0.0)):
        f = th.hand_force_n(OperatorView(t, x, v, None))
        lead = t + p.anticipation_s
        expected = p.arm_stiffness_n_m * (ref.position_m(lead) - x) + p.arm_damping_n_s_m * (
            ref.velocity_m_s(lead) - v
        )
        assert f == pytest.approx(expected, rel=1e-12)
    assert p.arm_damping_n_s_m == pytest.approx(
        2 * p.arm_damping_ratio * math.sqrt(p.arm_stiffness_n_m * p.limb_mass_kg)
    )


def test_a_step_in_the_seen_drawer_acts_only_after_the_visual_delay() -> None:
    p = dataclasses.replace(QUIET, visual_delay_s=0.15)
    n_delay = 150
    k_step = 400

    def forces(step: bool) -> np.ndarray:
        th = SimulatedTherapist(p, constant(0.1), np.random.default_rng(0), DT)
        assert th.visual_delay_s == pytest.approx(0.15)
        out = np.zeros(1000)
        for k in range(1000):
            seen = 0.05 if step and k >= k_step else 0.1
            out[k] = th.hand_force_n(OperatorView(k * DT, 0.1, 0.0, seen))
        return out

    base, stepped = forces(False), forces(True)
    np.testing.assert_array_equal(base[: k_step + n_delay], stepped[: k_step + n_delay])
    assert stepped[k_step + n_delay] > base[k_step + n_delay] + 1.0  # pulls harder: drawer behind
    # the proportional part is immediate on arrival: K_arm · k_p · (error − deadband)
    jump = p.arm_stiffness_n_m * p.correction_gain * (0.05 - p.visual_deadband_m)
    assert stepped[k_step + n_delay] - base[k_step + n_delay] == pytest.approx(jump, rel=0.01)


def test_noise_std_grows_with_force_and_is_low_passed() -> None:
    p = TherapistParams(noise_force_fraction=0.1, noise_floor_n=0.2, noise_cutoff_hz=7.0,
                        max_force_n=500.0)
    n = 40000
    stds = []
    for offset_m in (0.005, 0.05):  # K·d ≈ 1.75 N and 17.5 N
        th = SimulatedTherapist(p, constant(0.0), np.random.default_rng(5), DT)
        f = np.array([th.hand_force_n(OperatorView(k * DT, -offset_m, 0.0, None))
                      for k in range(n)])
        command = p.arm_stiffness_n_m * offset_m
        noise = f - command
        expected = p.noise_force_fraction * command + p.noise_floor_n
        assert noise.std() == pytest.approx(expected, rel=0.1)
        stds.append(noise.std())
        z = noise / noise.std()
        a = math.exp(-2 * math.pi * p.noise_cutoff_hz * DT)
        for lag in (1, 10, 30):
            assert np.mean(z[lag:] * z[:-lag]) == pytest.approx(a**lag, abs=0.05)
    assert stds[1] > 4 * stds[0]


def test_strength_limits_the_force() -> None:
    p = dataclasses.replace(QUIET, max_force_n=30.0)
    th = SimulatedTherapist(p, constant(0.25), np.random.default_rng(0), DT)
    f = th.hand_force_n(OperatorView(0.0, 0.0, 0.0, None))  # K·0.25 m ≫ 30 N
    assert f == 30.0 and th.saturated_ticks == 1
    assert th.command_n > 30.0


def test_integral_correction_removes_a_steady_visual_error() -> None:
    # A spring holds the handle back: feedforward alone would stop short; the person sees it.
    p = dataclasses.replace(QUIET, visual_delay_s=0.15, correction_rate_1_s=1.5)
    th = SimulatedTherapist(p, constant(0.2), np.random.default_rng(0), DT)
    x = v = 0.0
    for k in range(15000):
        f = th.hand_force_n(OperatorView(k * DT, x, v, x))
        v += DT * (f - 80.0 * v - 60.0 * x) / 5.0
        x += DT * v
    assert x == pytest.approx(0.2, abs=1.5 * p.visual_deadband_m)


def test_reset_forgets_what_was_seen() -> None:
    th = SimulatedTherapist(QUIET, constant(0.1), np.random.default_rng(0), DT)
    first = [th.hand_force_n(OperatorView(k * DT, 0.1, 0.0, 0.0)) for k in range(500)]
    th.reset()
    again = [th.hand_force_n(OperatorView(k * DT, 0.1, 0.0, 0.0)) for k in range(500)]
    assert first == again


def test_participants_are_drawn_within_the_ranges(rng: np.random.Generator) -> None:
    pop = TherapistPopulationConfig()
    people = [sample_participant(rng, pop) for _ in range(100)]
    for f in dataclasses.fields(TherapistParams):
        lo, hi = getattr(pop, f.name)
        values = np.array([getattr(person, f.name) for person in people])
        assert values.min() >= lo and values.max() <= hi, f.name
        assert values.std() > 0.1 * (hi - lo) / math.sqrt(12), f.name


def test_trials_vary_around_the_participant(rng: np.random.Generator) -> None:
    person = TherapistParams(trial_variation=0.1)
    trials = [sample_trial(person, rng) for _ in range(400)]
    k = np.array([t.arm_stiffness_n_m for t in trials]) / person.arm_stiffness_n_m
    assert np.log(k).std() == pytest.approx(0.1, rel=0.15)
    assert np.abs(np.log(k)).max() <= 0.2 + 1e-12
    assert all(t.max_force_n == person.max_force_n for t in trials)
    steady = TherapistParams(trial_variation=0.0)
    assert sample_trial(steady, rng) == steady


def test_bad_parameters_are_rejected() -> None:
    with pytest.raises(ConfigError, match="arm_stiffness_n_m"):
        TherapistParams(arm_stiffness_n_m=0.0)
    with pytest.raises(ConfigError, match="dt_s"):
        SimulatedTherapist(TherapistParams(), constant(0.0), np.random.default_rng(0), -1.0)
