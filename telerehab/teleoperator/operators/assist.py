"""Simulated therapists of seed 002: two assisting populations, and pull-and-release.

- :class:`AssistingTherapist` (population ``affine_spring``): once the drawer slows, an arm
  spring aimed past the full opening, F = k (aim − x) − d v, ramped in; its force is affine in
  the position, the shape of the ``offset``/``affine`` stiffness fits.
- :class:`VelocityReactionTherapist` (population ``velocity_reaction``): reacts, after a
  visuomotor delay, to the drawer moving slower than a desired speed profile, with a
  proportional and an accumulated (integral) effort, a muscle lag and saturation; its force is
  no spring in the position, shaped like neither stiffness method.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from dataclasses import dataclass
from enum import IntEnum
from typing import Protocol

import numpy as np

from telerehab.teleoperator.operators.base import Operator, OperatorView
from telerehab.validation import bounded, check_fields


class Phase(IntEnum):
    """What the therapist's hand is doing (recorded as ``assist_phase``)."""

    ALONE = 0
    """Not touching: the patient works alone."""
    HELPING = 1
    """Pushing (assisting, or pulling the drawer open)."""
    RELEASED = 2
    """Let go after pulling the drawer open: the patient alone again."""


@dataclass(frozen=True, slots=True)
class AssistParams:
    """How the simulated therapist of seed 002 helps (defaults: a typical therapist).

    Attributes:
        slow_speed_m_s: the therapist steps in when the drawer, having started, moves slower
            than this [m/s] ("when the motion of the patient alone begins to slow").
        reaction_s: how long the slowing must last before they act (reaction time) [s].
        ramp_s: how long their force takes to build up [s].
        stiffness_n_m: their arm's stiffness towards where they aim [N/m].
        damping_n_s_m: their arm's damping [N·s/m].
        aim_beyond_m: they aim this far past the full opening, so they push it home [m].
        max_force_n: their strength [N].
        noise_force_fraction: signal-dependent motor noise std / |force|.
        noise_floor_n: motor noise std at zero force [N].
        trial_variation: coefficient of variation of the parameters from trial to trial.
    """

    slow_speed_m_s: float = bounded(0.03, gt=0.0, le=1.0)
    reaction_s: float = bounded(0.25, ge=0.0, le=5.0)
    ramp_s: float = bounded(0.4, gt=0.0, le=5.0)
    stiffness_n_m: float = bounded(200.0, gt=0.0, le=5000.0)
    damping_n_s_m: float = bounded(15.0, ge=0.0, le=1000.0)
    aim_beyond_m: float = bounded(0.10, ge=0.0, le=0.5)
    max_force_n: float = bounded(30.0, gt=0.0, le=200.0)
    noise_force_fraction: float = bounded(0.05, ge=0.0, le=1.0)
    noise_floor_n: float = bounded(0.2, ge=0.0, le=20.0)
    trial_variation: float = bounded(0.08, ge=0.0, le=0.5)

    def __post_init__(self) -> None:
        check_fields(self)

    def vary(self, rng: np.random.Generator) -> AssistParams:
        """This therapist on one trial: reaction, stiffness, damping, aim scaled by exp(σ·z)."""
        names = ("reaction_s", "stiffness_n_m", "damping_n_s_m", "aim_beyond_m")
        z = np.clip(rng.standard_normal(len(names)), -2.0, 2.0)
        return dataclasses.replace(
            self,
            **{
                n: getattr(self, n) * math.exp(self.trial_variation * float(zi))
                for n, zi in zip(names, z, strict=True)
            },
        )


class _HandParams(Protocol):
    @property
    def noise_force_fraction(self) -> float: ...
    @property
    def noise_floor_n(self) -> float: ...
    @property
    def max_force_n(self) -> float: ...


class _Hand:
    """Signal-dependent, low-passed motor noise and the strength limit of one hand."""

    def __init__(self, params: _HandParams, rng: np.random.Generator, dt_s: float) -> None:
        self._p = params
        self._rng = rng
        self._ar = math.exp(-2.0 * math.pi * 7.0 * dt_s)
        self._ar_in = math.sqrt(1.0 - self._ar * self._ar)
        self._state = 0.0

    def reset(self) -> None:
        self._state = 0.0

    def __call__(self, command_n: float) -> float:
        p = self._p
        self._state = self._ar * self._state + self._ar_in * float(self._rng.standard_normal())
        f = command_n + (p.noise_force_fraction * abs(command_n) + p.noise_floor_n) * self._state
        return max(-p.max_force_n, min(p.max_force_n, f))


class AssistingTherapist(Operator):
    """Helps the patient open the drawer once its motion slows (seed 002 III-A, assisted).

    Until the drawer has moved ``start_m`` and then stayed slower than ``slow_speed_m_s`` for
    ``reaction_s`` the hand rests on the handle without pushing; then the therapist pushes
    towards ``full_m + aim_beyond_m`` with their arm's stiffness and damping, the force building
    up over ``ramp_s``, and keeps pushing to the end of the trial (holding the drawer open).

    Args:
        params: this trial's parameters.
        full_m: the full opening [m].
        rng: source of the motor noise.
        dt_s: tick period [s].
        start_m: how far the drawer must have moved before slowing counts [m].
    """

    def __init__(
        self,
        params: AssistParams,
        full_m: float,
        rng: np.random.Generator,
        dt_s: float,
        start_m: float = 0.01,
    ) -> None:
        self.params = params
        self.full_m = full_m
        self.dt_s = dt_s
        self.start_m = start_m
        self._hand = _Hand(params, rng, dt_s)
        self.reset()

    def reset(self) -> None:
        """A new trial: not helping yet."""
        self._hand.reset()
        self._slow_s = 0.0
        self._since_s: float | None = None
        self.phase = Phase.ALONE

    def hand_force_n(self, view: OperatorView) -> float:
        """The push along the opening direction this tick [N]."""
        p = self.params
        x, v = view.handle_position_m, view.handle_velocity_m_s
        if self._since_s is None:
            moved = x >= self.start_m
            self._slow_s = self._slow_s + self.dt_s if moved and v < p.slow_speed_m_s else 0.0
            if self._slow_s >= p.reaction_s:
                self._since_s = view.time_s
                self.phase = Phase.HELPING
            return 0.0
        ramp = min(1.0, (view.time_s - self._since_s) / p.ramp_s)
        aim = self.full_m + p.aim_beyond_m
        command = ramp * max(0.0, p.stiffness_n_m * (aim - x) - p.damping_n_s_m * v)
        return self._hand(command)


class PullAndRelease(Operator):
    """Pulls the drawer to its full opening, holds it, lets go (seed 002 III-A, unassisted).

    The patient works alone until ``pull_at_s``; the therapist then pulls towards the full
    opening until the drawer is within ``reach_m`` of it, holds it there ``hold_s`` and lets go:
    from then on (phase ``RELEASED``) the patient and the drawer's springs move it back, so the
    unassisted force profile covers the whole travel.

    Args:
        params: the therapist's parameters (stiffness, damping, strength, noise).
        full_m: the full opening [m].
        rng: source of the motor noise.
        dt_s: tick period [s].
        pull_at_s: when the pull starts [s].
        hold_s: how long the drawer is held open [s].
        reach_m: how close to the full opening counts as open [m].
    """

    def __init__(
        self,
        params: AssistParams,
        full_m: float,
        rng: np.random.Generator,
        dt_s: float,
        *,
        pull_at_s: float = 4.0,
        hold_s: float = 0.5,
        reach_m: float = 0.003,
    ) -> None:
        self.params = params
        self.full_m = full_m
        self.dt_s = dt_s
        self.pull_at_s = pull_at_s
        self.hold_s = hold_s
        self.reach_m = reach_m
        self._hand = _Hand(params, rng, dt_s)
        self.reset()

    def reset(self) -> None:
        """A new trial: the patient alone first."""
        self._hand.reset()
        self._held_s = 0.0
        self.phase = Phase.ALONE

    def hand_force_n(self, view: OperatorView) -> float:
        """The pull along the opening direction this tick [N] (0 before and after)."""
        if self.phase == Phase.RELEASED or view.time_s < self.pull_at_s:
            return 0.0
        p = self.params
        self.phase = Phase.HELPING
        x, v = view.handle_position_m, view.handle_velocity_m_s
        if x >= self.full_m - self.reach_m:
            self._held_s += self.dt_s
            if self._held_s >= self.hold_s:
                self.phase = Phase.RELEASED
                return 0.0
        aim = self.full_m + p.aim_beyond_m
        return self._hand(max(0.0, p.stiffness_n_m * (aim - x) - p.damping_n_s_m * v))


@dataclass(frozen=True, slots=True)
class VelocityReactionParams:
    """A therapist who helps when the drawer is slower than they want it (population 2).

    The desired speed over the travel u = x / full is v_d = peak · sin(π u) in the first half,
    max(end, peak · sin(π u)) in the second, until ``settle_m`` short of the full opening,
    then 0 (hold it open).

    Attributes:
        peak_speed_m_s: desired speed at mid-travel [m/s].
        end_speed_m_s: the least desired speed before the full opening [m/s].
        settle_m: from this far short of the full opening on, the desired speed is 0 [m].
        delay_s: visuomotor delay: they react to the position and speed of ``delay_s`` ago [s].
        gain_n_s_m: proportional effort per m/s of shortfall [N·s/m].
        integral_n_m: accumulated effort per metre of integrated shortfall [N/m] (the effort
            never goes below 0: they do not pull the drawer back).
        muscle_s: time constant of the force build-up (muscle activation) [s].
        max_force_n: their strength [N] (saturation).
        noise_force_fraction: signal-dependent motor noise std / |force|.
        noise_floor_n: motor noise std at zero force [N].
        trial_variation: coefficient of variation of the parameters from trial to trial.
    """

    peak_speed_m_s: float = bounded(0.10, gt=0.0, le=1.0)
    end_speed_m_s: float = bounded(0.02, ge=0.0, le=1.0)
    settle_m: float = bounded(0.003, ge=0.0, le=0.1)
    delay_s: float = bounded(0.18, ge=0.0, le=1.0)
    gain_n_s_m: float = bounded(60.0, ge=0.0, le=5000.0)
    integral_n_m: float = bounded(250.0, ge=0.0, le=20000.0)
    muscle_s: float = bounded(0.08, gt=0.0, le=2.0)
    max_force_n: float = bounded(30.0, gt=0.0, le=200.0)
    noise_force_fraction: float = bounded(0.05, ge=0.0, le=1.0)
    noise_floor_n: float = bounded(0.2, ge=0.0, le=20.0)
    trial_variation: float = bounded(0.08, ge=0.0, le=0.5)

    def __post_init__(self) -> None:
        check_fields(self)

    def vary(self, rng: np.random.Generator) -> VelocityReactionParams:
        """This therapist on one trial: peak speed, delay and gains scaled by exp(σ·z)."""
        names = ("peak_speed_m_s", "delay_s", "gain_n_s_m", "integral_n_m")
        z = np.clip(rng.standard_normal(len(names)), -2.0, 2.0)
        return dataclasses.replace(
            self,
            **{
                n: getattr(self, n) * math.exp(self.trial_variation * float(zi))
                for n, zi in zip(names, z, strict=True)
            },
        )

    def desired_speed_m_s(self, x_m: float, full_m: float) -> float:
        """v_d at opening ``x_m`` [m/s] (see the class docstring)."""
        if x_m >= full_m - self.settle_m:
            return 0.0
        u = min(max(x_m / full_m, 0.0), 1.0)
        bell = self.peak_speed_m_s * math.sin(math.pi * u)
        return bell if u < 0.5 else max(self.end_speed_m_s, bell)


class VelocityReactionTherapist(Operator):
    """Assists in proportion to the delayed speed shortfall and its integral (population 2).

    Each tick: e = v_d(x(t − τ)) − v(t − τ); the accumulated effort E += k_i e dt, kept ≥ 0;
    the command max(0, k_p e + E) passes a first-order muscle lag and the hand (noise,
    strength limit). Phase ``HELPING`` from the first tick with a positive command on.

    Args:
        params: this trial's parameters.
        full_m: the full opening [m].
        rng: source of the motor noise.
        dt_s: tick period [s].
    """

    def __init__(
        self,
        params: VelocityReactionParams,
        full_m: float,
        rng: np.random.Generator,
        dt_s: float,
    ) -> None:
        self.params = params
        self.full_m = full_m
        self.dt_s = dt_s
        self._hand = _Hand(params, rng, dt_s)
        self._lag = max(0, round(params.delay_s / dt_s))
        self._muscle = 1.0 - math.exp(-dt_s / params.muscle_s)
        self.reset()

    def reset(self) -> None:
        """A new trial: nothing perceived, no effort."""
        self._hand.reset()
        self._seen: deque[tuple[float, float]] = deque()
        self._effort_n = 0.0
        self._force_n = 0.0
        self.phase = Phase.ALONE

    def hand_force_n(self, view: OperatorView) -> float:
        """The push along the opening direction this tick [N]."""
        p = self.params
        self._seen.append((view.handle_position_m, view.handle_velocity_m_s))
        if len(self._seen) <= self._lag:
            x, v = self._seen[0]
        else:
            x, v = self._seen.popleft()
        shortfall = p.desired_speed_m_s(x, self.full_m) - v
        self._effort_n = max(0.0, self._effort_n + p.integral_n_m * shortfall * self.dt_s)
        command = max(0.0, p.gain_n_s_m * shortfall + self._effort_n)
        self._force_n += self._muscle * (command - self._force_n)
        if self.phase == Phase.ALONE and command > 0.0:
            self.phase = Phase.HELPING
        return self._hand(self._force_n) if self.phase == Phase.HELPING else 0.0
