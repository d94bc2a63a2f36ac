"""A simulated therapist tracking the displayed reference with a person's limits (delay, noise)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from telerehab.config.master import TherapistPopulationConfig
from telerehab.errors import ConfigError
from telerehab.teleoperator.operators.base import Operator, OperatorView
from telerehab.teleoperator.operators.reference import ReferenceTrajectory
from telerehab.validation import bounded, check_fields

_NOISE_BLOCK = 4096
"""Standard normal draws made at once for the motor noise (refilled in place when used up)."""
_TRIAL_VARIED = (
    "visual_delay_s",
    "anticipation_s",
    "arm_stiffness_n_m",
    "arm_damping_ratio",
    "correction_gain",
    "correction_rate_1_s",
)
"""The parameters `sample_trial` perturbs from trial to trial."""
_TRIAL_CLIP_SIGMAS = 2.0
"""Per-trial perturbations are clipped to ± this many standard deviations."""


@dataclass(frozen=True, slots=True)
class TherapistParams:
    """One participant's (or one trial's) parameters; the defaults are a typical participant.

    Attributes:
        visual_delay_s: visuomotor delay τ_v: the drawer position the person acts on is this old
            (on top of whatever the display's own path adds), in [s].
        anticipation_s: the person follows the known reference this far ahead of now, in [s]
            (feedforward that makes up for their own lag).
        arm_stiffness_n_m: arm stiffness K_arm about the intended hand position, in [N/m].
        arm_damping_ratio: ζ with B_arm = 2ζ√(K_arm·m_limb).
        limb_mass_kg: effective hand–forearm mass m_limb, used only to turn ζ into B_arm [kg].
        correction_gain: proportional correction of the intent by the delayed visual error [m/m].
        correction_rate_1_s: integral correction rate on the delayed visual error [1/s].
        correction_limit_m: largest accumulated (integral) correction in [m].
        visual_deadband_m: visual errors smaller than this are not acted on, in [m].
        max_force_n: the strongest pull or push the person exerts, in [N].
        noise_force_fraction: signal-dependent motor noise: std = fraction × |force| + floor.
        noise_floor_n: motor noise std at zero force, in [N].
        noise_cutoff_hz: corner frequency of the (first-order low-passed) motor noise, in [Hz].
        trial_variation: coefficient of variation of the trial-to-trial perturbation.
    """

    visual_delay_s: float = bounded(0.17, ge=0.0, le=2.0)
    anticipation_s: float = bounded(0.10, ge=0.0, le=2.0)
    arm_stiffness_n_m: float = bounded(350.0, gt=0.0, le=20000.0)
    arm_damping_ratio: float = bounded(0.8, gt=0.0, le=20.0)
    limb_mass_kg: float = bounded(1.6, gt=0.0, le=50.0)
    correction_gain: float = bounded(0.5, ge=0.0, le=20.0)
    correction_rate_1_s: float = bounded(1.0, ge=0.0, le=100.0)
    correction_limit_m: float = bounded(0.05, ge=0.0, le=1.0)
    visual_deadband_m: float = bounded(0.002, ge=0.0, le=0.1)
    max_force_n: float = bounded(40.0, gt=0.0, le=500.0)
    noise_force_fraction: float = bounded(0.08, ge=0.0, le=1.0)
    noise_floor_n: float = bounded(0.25, ge=0.0, le=50.0)
    noise_cutoff_hz: float = bounded(7.0, gt=0.0, le=500.0)
    trial_variation: float = bounded(0.07, ge=0.0, le=0.5)

    def __post_init__(self) -> None:
        check_fields(self)

    @property
    def arm_damping_n_s_m(self) -> float:
        """B_arm = 2ζ√(K_arm·m_limb) in [N·s/m]."""
        return 2.0 * self.arm_damping_ratio * math.sqrt(self.arm_stiffness_n_m * self.limb_mass_kg)


def sample_participant(
    rng: np.random.Generator, population: TherapistPopulationConfig
) -> TherapistParams:
    """Draw one participant: every parameter uniformly from its configured (low, high) range."""
    values = {
        f.name: float(rng.uniform(*getattr(population, f.name)))
        for f in dataclasses.fields(TherapistParams)
    }
    return TherapistParams(**values)


def sample_trial(params: TherapistParams, rng: np.random.Generator) -> TherapistParams:
    """One trial of a participant: the parameters in ``_TRIAL_VARIED`` scaled by exp(σ·z).

    z ~ N(0, 1) clipped to ±2, σ = ``params.trial_variation``; a person is never quite the same
    twice, and some are steadier than others (seed 003 Fig. 7c).
    """
    sigma = params.trial_variation
    z = np.clip(rng.standard_normal(len(_TRIAL_VARIED)), -_TRIAL_CLIP_SIGMAS, _TRIAL_CLIP_SIGMAS)
    changes = {
        name: getattr(params, name) * math.exp(sigma * float(zi))
        for name, zi in zip(_TRIAL_VARIED, z, strict=True)
    }
    return dataclasses.replace(params, **changes)


class SimulatedTherapist(Operator):
    """A person holding a handle and making the displayed drawer follow a known reference.

    Each tick, with r the reference, x_h/v_h the handle (felt at once, through the arm) and y the
    seen drawer delayed by τ_v (a ring buffer of seen positions):

        e     = deadband(r(t − τ_v) − y(t − τ_v))             delayed visual error
        ξ    += dt·k_i·e,  |ξ| <= ξ_max                        integral correction
        x_int = r(t + t_a) + k_p·e + ξ,  v_int = ṙ(t + t_a)     feedforward + correction
        F_cmd = K_arm·(x_int − x_h) + B_arm·(v_int − v_h)      arm impedance
        F     = clip(F_cmd + (c·|F_cmd| + σ₀)·n(t), ±F_max)    motor noise, strength

    n(t) is unit-variance noise low-passed at ``noise_cutoff_hz`` (an AR(1) process). Before
    anything is seen (y is None) only the feedforward acts. The model knows nothing of the
    path: in RMKT the handle is the robot's and y the drawer itself; in TMKT the handle is the
    master's and y comes through the link; only the views differ.

    Args:
        params: this trial's parameters.
        reference: the reference displayed to the person.
        rng: the source of the motor noise (seeded by the caller).
        dt_s: the tick period in [s]; views must come once per tick.

    Raises:
        ConfigError: ``dt_s`` not positive.

    Attributes:
        visual_delay_s: the delay actually applied, τ_v rounded to whole ticks, in [s].
        intent_m: the last intended hand position [m].
        command_n: the last arm force before noise and saturation [N].
        noise_n: the last motor noise sample [N].
        saturated_ticks: ticks at which the person's strength limited the force.
    """

    def __init__(
        self,
        params: TherapistParams,
        reference: ReferenceTrajectory,
        rng: np.random.Generator,
        dt_s: float,
    ) -> None:
        if not (math.isfinite(dt_s) and dt_s > 0.0):
            raise ConfigError(f"dt_s = {dt_s!r}: must be a finite number > 0")
        self.params = params
        self.reference = reference
        self.dt_s = dt_s
        self._rng = rng
        self._n_delay = int(round(params.visual_delay_s / dt_s))
        self.visual_delay_s = self._n_delay * dt_s
        self._k = params.arm_stiffness_n_m
        self._b = params.arm_damping_n_s_m
        self._ar = math.exp(-2.0 * math.pi * params.noise_cutoff_hz * dt_s)
        self._ar_in = math.sqrt(1.0 - self._ar * self._ar)
        self._block = np.empty(_NOISE_BLOCK)
        self._seen: list[float] = [math.nan] * max(self._n_delay, 1)
        self.reset()

    def reset(self) -> None:
        """Start a trial: nothing seen yet, no correction, no noise memory (the stream goes on)."""
        for i in range(len(self._seen)):
            self._seen[i] = math.nan
        self._head = 0
        self._xi_m = 0.0
        self._noise_state = 0.0
        self._normals: list[float] = []
        self._next = 0
        self.intent_m = 0.0
        self.command_n = 0.0
        self.noise_n = 0.0
        self.saturated_ticks = 0

    def _normal_block(self) -> None:
        """Draw the next block of standard normals for the motor noise."""
        self._rng.standard_normal(out=self._block)
        self._normals = self._block.tolist()
        self._next = 0

    def hand_force_n(self, view: OperatorView) -> float:
        """The hand's force on the handle this tick, in [N] (see the class docstring)."""
        p, ref, t = self.params, self.reference, view.time_s
        # Push this tick's seen drawer into the ring; take the one seen τ_v ago (NaN: nothing
        # seen then).
        seen_now = view.seen_drawer_m
        seen = math.nan if seen_now is None else seen_now
        if self._n_delay != 0:
            ring, head = self._seen, self._head
            seen, ring[head] = ring[head], seen
            self._head = (head + 1) % self._n_delay
        error = 0.0
        if not math.isnan(seen):
            raw = ref.position_m(t - self.visual_delay_s) - seen
            db = p.visual_deadband_m
            error = raw - db if raw > db else (raw + db if raw < -db else 0.0)
        lead_position_m, lead_velocity_m_s = ref.position_velocity(t + p.anticipation_s)
        intent = lead_position_m + p.correction_gain * error + self._xi_m
        command = self._k * (intent - view.handle_position_m) + self._b * (
            lead_velocity_m_s - view.handle_velocity_m_s
        )
        # Integrate the correction only while the arm is not already at full strength.
        if abs(command) < p.max_force_n or command * error < 0.0:
            xi = self._xi_m + self.dt_s * p.correction_rate_1_s * error
            lim = p.correction_limit_m
            self._xi_m = lim if xi > lim else (-lim if xi < -lim else xi)
        # _normal, inlined: the next standard normal of the block (refilled when used up).
        if self._next >= len(self._normals):
            self._normal_block()
        z = self._normals[self._next]
        self._next += 1
        self._noise_state = self._ar * self._noise_state + self._ar_in * z
        noise = (p.noise_force_fraction * abs(command) + p.noise_floor_n) * self._noise_state
        force = command + noise
        fmax = p.max_force_n
        if force > fmax or force < -fmax:
            force = fmax if force > 0.0 else -fmax
            self.saturated_ticks += 1
        self.intent_m, self.command_n, self.noise_n = intent, command, noise
        return force
