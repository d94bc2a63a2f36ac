"""A 1-D velocity policy from GMR that provably stops at the demonstrated goal."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from telerehab.errors import ConfigError
from telerehab.learning.errors import QueryError, TrainingDataError
from telerehab.learning.gmr import GMR
from telerehab.validation import bounded, check_fields

_GRID_POINTS = 256  # samples of the demonstrated range used to find the peak GMR speed


@dataclass(frozen=True)
class StableBlendConfig:
    """Blend parameters relative to the demonstrations (see ``from_demonstrations``).

    Attributes:
        gain_per_s: attractor gain k in [1/s], > 0: near the goal ẋ ≈ −k (x − x_g).
        blend_fraction: blend distance δ as a fraction of the demonstrated range |x_g − x_s|,
            in (0, 1].
        min_speed_fraction: approach-speed floor v_min as a fraction of the peak GMR speed
            towards the goal over the demonstrated range, in (0, 1].
    """

    gain_per_s: float = bounded(2.0, gt=0.0)
    blend_fraction: float = bounded(0.1, gt=0.0, le=1.0)
    min_speed_fraction: float = bounded(0.05, gt=0.0, le=1.0)

    def __post_init__(self) -> None:
        check_fields(self)


class StableVelocityPolicy:
    r"""Desired velocity ẋ = v(x) that imitates GMR and converges to the goal without overshoot.

    Plain GMR on position → velocity has no attractor at the goal: when demonstrations end at
    slightly different places the regressed velocity at the mean goal is not zero, and rollouts
    run past it (references.md §5). This policy blends the GMR velocity into a linear attractor.

    With s = sign(x_g − x_s) the demonstrated direction, d = s (x_g − x) the distance still to
    go (d > 0 before the goal, d < 0 past it), t = min(d/δ, 1), α = t²(3 − 2t) (a C¹ blend,
    0 at the goal, 1 from δ onwards) and g(x) = max(s·v_gmr(x), 0) the GMR speed clipped to the
    direction of the goal:

        w(d) = k d                                         for d ≤ 0,
        w(d) = max(α g + (1 − α) k d,  v_min t)            for d > 0,
        v(x) = s w(d).

    Claim: x_g is the only equilibrium, sign v(x) = sign(x_g − x) everywhere, and ẋ = v(x)
    converges to x_g monotonically (never crossing it) from any start.

    The proof and the bound on the control step: ``docs/learning.md``.

    Args:
        gmr: a 1-D in (position [m]) / 1-D out (velocity [m/s]) regression.
        goal_m: x_g in [m], e.g. the mean of the demonstrations' end points.
        start_m: x_s in [m], e.g. the mean of the start points; only its side of the goal
            matters (it fixes s).
        gain_per_s: k in [1/s], > 0.
        blend_distance_m: δ in [m], > 0.
        min_speed_m_s: v_min in [m/s], > 0.

    Raises:
        ConfigError: the GMR is not 1-D/1-D, start equals goal, or a parameter is not positive.
    """

    def __init__(
        self,
        gmr: GMR,
        *,
        goal_m: float,
        start_m: float,
        gain_per_s: float,
        blend_distance_m: float,
        min_speed_m_s: float,
    ) -> None:
        if len(gmr.input_dims) != 1 or len(gmr.output_dims) != 1:
            raise ConfigError(
                f"StableVelocityPolicy needs a 1-D in / 1-D out GMR, got inputs {gmr.input_dims} "
                f"and outputs {gmr.output_dims}"
            )
        for name, val in (
            ("goal_m", goal_m),
            ("start_m", start_m),
            ("gain_per_s", gain_per_s),
            ("blend_distance_m", blend_distance_m),
            ("min_speed_m_s", min_speed_m_s),
        ):
            if not math.isfinite(val):
                raise ConfigError(f"{name} must be finite, got {val}")
        if goal_m == start_m:
            raise ConfigError(f"start_m equals goal_m ({goal_m}); no direction of motion")
        for name, val in (
            ("gain_per_s", gain_per_s),
            ("blend_distance_m", blend_distance_m),
            ("min_speed_m_s", min_speed_m_s),
        ):
            if not val > 0.0:
                raise ConfigError(f"{name} must be > 0, got {val}")
        self._gmr = gmr
        self._goal = float(goal_m)
        self._start = float(start_m)
        self._dir = 1.0 if goal_m > start_m else -1.0
        self._k = float(gain_per_s)
        self._delta = float(blend_distance_m)
        self._v_min = float(min_speed_m_s)

    @classmethod
    def from_demonstrations(
        cls,
        gmr: GMR,
        positions_m: Sequence[ArrayLike],
        config: StableBlendConfig | None = None,
    ) -> StableVelocityPolicy:
        """Goal, start, δ and v_min from the demonstrations.

        x_g is the mean of the last samples, x_s the mean of the first samples,
        δ = blend_fraction·|x_g − x_s|, v_min = min_speed_fraction·max g(x) over a grid of the
        demonstrated range.

        Args:
            gmr: a 1-D/1-D regression position → velocity.
            positions_m: per demonstration, positions, shape (T_i,), in [m].
            config: blend parameters; ``StableBlendConfig()`` when omitted.

        Returns:
            The policy.

        Raises:
            TrainingDataError: no or empty demonstrations, or a GMR that never points at the goal.
            ConfigError: as the constructor.
        """
        cfg = config if config is not None else StableBlendConfig()
        demos = [np.asarray(p, dtype=np.float64).reshape(-1) for p in positions_m]
        if not demos or any(p.size == 0 for p in demos):
            raise TrainingDataError("need at least one non-empty demonstration")
        goal = float(np.mean([p[-1] for p in demos]))
        start = float(np.mean([p[0] for p in demos]))
        span = abs(goal - start)
        if not span > 0.0:
            raise TrainingDataError(f"demonstrations start and end at the same place ({goal} m)")
        direction = 1.0 if goal > start else -1.0
        grid = np.linspace(start, goal, _GRID_POINTS)[:, None]
        mean, _ = gmr.predict(grid)
        peak = float(np.max(direction * mean[:, 0]))
        if not peak > 0.0:
            raise TrainingDataError(
                "the GMR velocity never points from the demonstrated start to the goal"
            )
        return cls(
            gmr,
            goal_m=goal,
            start_m=start,
            gain_per_s=cfg.gain_per_s,
            blend_distance_m=cfg.blend_fraction * span,
            min_speed_m_s=cfg.min_speed_fraction * peak,
        )

    @property
    def goal_m(self) -> float:
        """Goal x_g in [m]."""
        return self._goal

    @property
    def start_m(self) -> float:
        """Demonstrated start x_s in [m]."""
        return self._start

    @property
    def direction(self) -> float:
        """Direction of motion s = sign(x_g − x_s), ±1."""
        return self._dir

    @property
    def gain_per_s(self) -> float:
        """Attractor gain k in [1/s]."""
        return self._k

    @property
    def blend_distance_m(self) -> float:
        """Blend distance δ in [m]."""
        return self._delta

    @property
    def min_speed_m_s(self) -> float:
        """Approach-speed floor v_min in [m/s]."""
        return self._v_min

    def _speed(self, d: float, v_gmr: float) -> float:
        """w(d) of the class docstring, in [m/s]."""
        if d <= 0.0:
            return self._k * d  # pure attractor past (or at) the goal
        t = d / self._delta
        if t > 1.0:
            t = 1.0
        alpha = t * t * (3.0 - 2.0 * t)  # C¹ blend: α(0) = 0, α(1) = 1, α'(0) = α'(1) = 0
        g = self._dir * v_gmr
        if g < 0.0:
            g = 0.0  # GMR clipped to the direction of the goal
        w = alpha * g + (1.0 - alpha) * self._k * d
        floor = self._v_min * t
        return w if w > floor else floor

    def velocity_and_variance(self, x_m: float) -> tuple[float, float]:
        """Desired velocity and the GMR variance at one position (one control tick).

        Args:
            x_m: current position in [m].

        Returns:
            ``(v_m_s, var_m2_s2)``: v(x) in [m/s] and the GMR output variance at x in [m²/s²]
            (of the imitated velocity, for logging; the attractor adds none).

        Raises:
            QueryError: ``x_m`` is not finite.
        """
        v_gmr, var = self._gmr.predict_one(x_m)
        d = self._dir * (self._goal - x_m)
        return self._dir * self._speed(d, v_gmr), var

    def velocity(self, x_m: float) -> float:
        """Desired velocity v(x) in [m/s] at position ``x_m`` in [m]."""
        return self.velocity_and_variance(x_m)[0]

    def velocity_batch(self, x_m: ArrayLike) -> NDArray[np.float64]:
        """v(x) for many positions.

        Args:
            x_m: positions, shape (M,), in [m].

        Returns:
            Velocities, shape (M,), in [m/s].

        Raises:
            QueryError: wrong shape or non-finite positions.
        """
        x = np.asarray(x_m, dtype=np.float64)
        if x.ndim != 1:
            raise QueryError(f"positions must have shape (M,), got {x.shape}")
        v_gmr, _ = self._gmr.predict(x[:, None])
        d = self._dir * (self._goal - x)  # distance to go
        t = np.clip(d / self._delta, 0.0, 1.0)
        alpha = t * t * (3.0 - 2.0 * t)
        g = np.maximum(self._dir * v_gmr[:, 0], 0.0)
        w = np.maximum(alpha * g + (1.0 - alpha) * self._k * d, self._v_min * t)
        w = np.where(d > 0.0, w, self._k * d)
        return self._dir * w

    def rollout(self, x0_m: float, dt_s: float, n_steps: int) -> NDArray[np.float64]:
        """Integrate ẋ = v(x) by explicit Euler, x_{n+1} = x_n + Δt v(x_n).

        Args:
            x0_m: start position in [m].
            dt_s: step Δt in [s], > 0.
            n_steps: number of steps, ≥ 0.

        Returns:
            Positions x_0 … x_n, shape (n_steps + 1,), in [m].

        Raises:
            ConfigError: non-positive step or negative count.
        """
        if not dt_s > 0.0 or n_steps < 0:
            raise ConfigError(f"need dt_s > 0 and n_steps ≥ 0, got {dt_s} and {n_steps}")
        out = np.empty(n_steps + 1)
        x = float(x0_m)
        out[0] = x
        for n in range(1, n_steps + 1):
            x += dt_s * self.velocity(x)
            out[n] = x
        return out
