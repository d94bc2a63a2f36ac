"""Seed 002's assisting therapists: when they help, how hard, and that population 2 is no spring."""

import dataclasses

import numpy as np
import pytest

from telerehab.errors import ConfigError
from telerehab.teleoperator.operators.assist import (
    AssistingTherapist,
    AssistParams,
    Phase,
    VelocityReactionParams,
    VelocityReactionTherapist,
)
from telerehab.teleoperator.operators.base import OperatorView

DT = 0.001
FULL = 0.25
QUIET = VelocityReactionParams(noise_force_fraction=0.0, noise_floor_n=0.0)


def drive(th: VelocityReactionTherapist, path: list[tuple[float, float]]) -> np.ndarray:
    """Forces for a prescribed drawer motion (position, velocity per tick), not a simulation."""
    return np.array([th.hand_force_n(OperatorView(k * DT, x, v, x)) for k, (x, v) in
                     enumerate(path)])


def test_no_help_while_the_drawer_keeps_up_with_the_desired_speed() -> None:
    p = QUIET
    th = VelocityReactionTherapist(p, FULL, np.random.default_rng(0), DT)
    x, path = 0.0, []
    for _ in range(3000):
        v = p.desired_speed_m_s(x, FULL) + 0.01  # always 10 mm/s faster than wanted
        path.append((x, v))
        x = min(x + DT * v, FULL)
    forces = drive(th, path)
    assert np.abs(forces).max() == 0.0
    assert th.phase == Phase.ALONE


def test_a_stalled_drawer_gets_help_only_after_the_delay_then_it_grows_and_saturates() -> None:
    p = QUIET
    th = VelocityReactionTherapist(p, FULL, np.random.default_rng(0), DT)
    # Moving a little faster than desired, then stuck at 150 mm from tick 500 on.
    stuck = 0.15
    before = [stuck - (500 - k) * 1e-5 for k in range(500)]
    path = [(x, p.desired_speed_m_s(x, FULL) + 0.001) for x in before]
    path += [(stuck, 0.0)] * 8000
    forces = drive(th, path)
    lag = round(p.delay_s / DT)
    assert np.abs(forces[: 500 + lag]).max() < 1e-9  # not before they can have seen it
    assert forces[500 + lag + 50] > 0.0
    late = forces[500 + lag + 100 :]
    assert np.all(np.diff(late[late < p.max_force_n]) >= -1e-12)  # the effort accumulates
    assert forces[-1] == pytest.approx(p.max_force_n)  # strength limit
    # The integral part: long after the first reaction the push is far above k_p × shortfall.
    assert forces[-1] > 3 * p.gain_n_s_m * p.desired_speed_m_s(stuck, FULL)


def test_the_velocity_reaction_is_not_a_function_of_position() -> None:
    """Same place, same speed, different history: different force (no spring in x)."""
    p = QUIET
    forces = []
    for slow_ticks in (200, 1500):
        th = VelocityReactionTherapist(p, FULL, np.random.default_rng(0), DT)
        path = [(0.15, 0.0)] * slow_ticks + [(0.15, p.desired_speed_m_s(0.15, FULL))] * 400
        forces.append(drive(th, path)[-1])
    assert forces[1] > forces[0] + 1.0


def test_it_holds_the_drawer_open_at_the_goal() -> None:
    p = QUIET
    th = VelocityReactionTherapist(p, FULL, np.random.default_rng(0), DT)
    # Slow on the way (effort builds), then at the full opening and still.
    path = [(0.2 + 1e-5 * k, 0.01) for k in range(2000)] + [(FULL, 0.0)] * 3000
    forces = drive(th, path)
    at_goal = forces[-1000:]
    assert at_goal.min() > 1.0  # still pushing: the desired speed there is 0, not the effort
    assert np.ptp(at_goal) < 1e-6


def test_trial_variation_changes_the_reaction_and_is_validated() -> None:
    varied = [VelocityReactionParams().vary(np.random.default_rng(s)) for s in (1, 2)]
    assert varied[0].delay_s != varied[1].delay_s
    assert varied[0].max_force_n == VelocityReactionParams().max_force_n
    with pytest.raises(ConfigError, match="delay_s"):
        VelocityReactionParams(delay_s=-0.1)
    with pytest.raises(ConfigError, match="gain_n_s_m"):
        dataclasses.replace(QUIET, gain_n_s_m=float("nan"))


def test_the_affine_spring_therapist_steps_in_after_the_slowing() -> None:
    p = dataclasses.replace(AssistParams(), noise_force_fraction=0.0, noise_floor_n=0.0)
    th = AssistingTherapist(p, FULL, np.random.default_rng(0), DT)
    path = [(0.1, 0.2)] * 100 + [(0.12, 0.0)] * 1500
    forces = np.array([th.hand_force_n(OperatorView(k * DT, x, v, x)) for k, (x, v) in
                       enumerate(path)])
    react = 100 + round(p.reaction_s / DT)
    assert np.abs(forces[:react]).max() == 0.0
    expected = p.stiffness_n_m * (FULL + p.aim_beyond_m - 0.12)  # the spring, fully ramped
    assert forces[-1] == pytest.approx(min(expected, p.max_force_n), rel=1e-9)
