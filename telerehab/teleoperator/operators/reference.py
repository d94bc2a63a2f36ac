"""The randomised reference trajectory shown to a participant (seed 003 VI-A, Fig. 6a)."""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from telerehab.config.master import ReferenceConfig
from telerehab.errors import ConfigError

F64 = NDArray[np.float64]

_DIRICHLET_CONCENTRATION = 3.0
"""How even the random splits of distance and time between segments are (larger: more even)."""
_MAX_DRAWS = 200
"""Draws of the splits before falling back to one smooth opening."""


class ReferenceTrajectory:
    """Drawer position against time through knots, joined by quintic (minimum-jerk) segments.

    Segment i runs from knot i to knot i+1 with h = t_{i+1} − t_i, τ = (t − t_i)/h,
    Δp = p_{i+1} − p_i and zero acceleration at both knots:

        p(τ) = p_i + Δp·(10τ³ − 15τ⁴ + 6τ⁵)
                   + h·v_i·(τ − 6τ³ + 8τ⁴ − 3τ⁵) + h·v_{i+1}·(−4τ³ + 7τ⁴ − 3τ⁵)

    With v_i = v_{i+1} = 0 this is the minimum-jerk segment. It is monotone when the knot
    velocities lie in [0, Δp/h] of both neighbouring segments (``random_reference`` keeps them
    there). Before the first knot the trajectory rests at p_0, after the last at p_n.

    Args:
        knot_times_s: knot times, strictly increasing, shape (n,), n >= 2, in [s].
        knot_positions_m: positions at the knots, shape (n,), in [m].
        knot_velocities_m_s: velocities at the knots, shape (n,), first and last 0, in [m/s].

    Raises:
        ConfigError: shapes differ, fewer than two knots, values not finite, times not strictly
            increasing, or the end velocities are not zero.
    """

    def __init__(
        self,
        knot_times_s: Sequence[float] | F64,
        knot_positions_m: Sequence[float] | F64,
        knot_velocities_m_s: Sequence[float] | F64,
    ) -> None:
        t = np.array(knot_times_s, dtype=float)
        p = np.array(knot_positions_m, dtype=float)
        v = np.array(knot_velocities_m_s, dtype=float)
        if t.ndim != 1 or t.shape != p.shape or t.shape != v.shape or t.size < 2:
            raise ConfigError(
                f"knots must be three arrays of one equal length >= 2; got shapes {t.shape}, "
                f"{p.shape}, {v.shape}"
            )
        for name, arr in (("times", t), ("positions", p), ("velocities", v)):
            if not np.all(np.isfinite(arr)):
                raise ConfigError(f"knot {name} must be finite; got {arr.tolist()}")
        if not np.all(np.diff(t) > 0.0):
            raise ConfigError(f"knot times must be strictly increasing; got {t.tolist()}")
        if v[0] != 0.0 or v[-1] != 0.0:
            raise ConfigError(f"the first and last knot velocities must be 0; got {v.tolist()}")
        for arr in (t, p, v):
            arr.flags.writeable = False
        self._t, self._p, self._v = t, p, v
        self._h = np.diff(t)
        self._dp = np.diff(p)
        # Plain-float copies for the per-tick scalar path (no numpy scalars, no allocation).
        self._t_list = [float(x) for x in t]
        self._p_list = [float(x) for x in p]
        self._v_list = [float(x) for x in v]

    @property
    def knot_times_s(self) -> F64:
        """Knot times, shape (n,), in [s] (read-only)."""
        return self._t

    @property
    def knot_positions_m(self) -> F64:
        """Knot positions, shape (n,), in [m] (read-only)."""
        return self._p

    @property
    def knot_velocities_m_s(self) -> F64:
        """Knot velocities, shape (n,), in [m/s] (read-only)."""
        return self._v

    @property
    def start_m(self) -> float:
        """Position before and at the first knot, in [m]."""
        return self._p_list[0]

    @property
    def final_m(self) -> float:
        """Position at and after the last knot, in [m]."""
        return self._p_list[-1]

    @property
    def end_s(self) -> float:
        """Time of the last knot, after which the trajectory rests at ``final_m``, in [s]."""
        return self._t_list[-1]

    def position_m(self, t_s: float) -> float:
        """Reference position at one time [s], in [m] (scalar path, for the control loop)."""
        t_list = self._t_list
        if not t_s > t_list[0]:
            return self._p_list[0]
        if t_s >= t_list[-1]:
            return self._p_list[-1]
        # The segment: index i, h = t_{i+1} − t_i, τ = (t − t_i)/h in [0, 1].
        i = bisect.bisect_right(t_list, t_s) - 1
        t0 = t_list[i]
        h = t_list[i + 1] - t0
        tau = (t_s - t0) / h
        p_list, v_list = self._p_list, self._v_list
        p0, p1 = p_list[i], p_list[i + 1]
        v0, v1 = v_list[i], v_list[i + 1]
        t2 = tau * tau
        t3 = t2 * tau
        t4 = t3 * tau
        t5 = t4 * tau
        return (
            p0
            + (p1 - p0) * (10.0 * t3 - 15.0 * t4 + 6.0 * t5)
            + h * v0 * (tau - 6.0 * t3 + 8.0 * t4 - 3.0 * t5)
            + h * v1 * (-4.0 * t3 + 7.0 * t4 - 3.0 * t5)
        )

    def velocity_m_s(self, t_s: float) -> float:
        """Reference velocity at one time [s], in [m/s] (scalar path)."""
        t_list = self._t_list
        if not t_s > t_list[0] or t_s >= t_list[-1]:
            return 0.0
        i = bisect.bisect_right(t_list, t_s) - 1  # the segment, as in position_m
        t0 = t_list[i]
        h = t_list[i + 1] - t0
        tau = (t_s - t0) / h
        p_list, v_list = self._p_list, self._v_list
        p0, p1 = p_list[i], p_list[i + 1]
        v0, v1 = v_list[i], v_list[i + 1]
        t2 = tau * tau
        t3 = t2 * tau
        t4 = t3 * tau
        return (
            (p1 - p0) * 30.0 * t2 * (1.0 - tau) ** 2 / h
            + v0 * (1.0 - 18.0 * t2 + 32.0 * t3 - 15.0 * t4)
            + v1 * (-12.0 * t2 + 28.0 * t3 - 15.0 * t4)
        )

    def position_velocity(self, t_s: float) -> tuple[float, float]:
        """``(position_m(t_s), velocity_m_s(t_s))`` in one segment search (scalar path).

        The same expressions as the two methods, so the same floats.
        """
        t_list = self._t_list
        if not t_s > t_list[0]:
            return self._p_list[0], 0.0
        if t_s >= t_list[-1]:
            return self._p_list[-1], 0.0
        i = bisect.bisect_right(t_list, t_s) - 1  # the segment, as in position_m
        t0 = t_list[i]
        h = t_list[i + 1] - t0
        tau = (t_s - t0) / h
        p_list, v_list = self._p_list, self._v_list
        p0, p1 = p_list[i], p_list[i + 1]
        v0, v1 = v_list[i], v_list[i + 1]
        t2 = tau * tau
        t3 = t2 * tau
        t4 = t3 * tau
        t5 = t4 * tau
        position_m = (
            p0
            + (p1 - p0) * (10.0 * t3 - 15.0 * t4 + 6.0 * t5)
            + h * v0 * (tau - 6.0 * t3 + 8.0 * t4 - 3.0 * t5)
            + h * v1 * (-4.0 * t3 + 7.0 * t4 - 3.0 * t5)
        )
        velocity_m_s = (
            (p1 - p0) * 30.0 * t2 * (1.0 - tau) ** 2 / h
            + v0 * (1.0 - 18.0 * t2 + 32.0 * t3 - 15.0 * t4)
            + v1 * (-12.0 * t2 + 28.0 * t3 - 15.0 * t4)
        )
        return position_m, velocity_m_s

    def sample(self, t_s: F64) -> tuple[F64, F64]:
        """Reference position and velocity at many times (vectorised path).

        Args:
            t_s: times, any shape, in [s].

        Returns:
            (position_m, velocity_m_s), each of the shape of ``t_s``, in [m] and [m/s].
        """
        t = np.asarray(t_s, dtype=float)
        knots = self._t
        i = np.clip(np.searchsorted(knots, t, side="right") - 1, 0, knots.size - 2)
        h = self._h[i]
        tau = np.clip((t - knots[i]) / h, 0.0, 1.0)  # clipping makes the ends rest
        dp, v0, v1 = self._dp[i], self._v[i], self._v[i + 1]
        t2, t3 = tau**2, tau**3
        t4, t5 = t3 * tau, t3 * t2
        # p = p_i + Δp·(10τ³ − 15τ⁴ + 6τ⁵) + h·v_i·(τ − 6τ³ + 8τ⁴ − 3τ⁵)
        #         + h·v_{i+1}·(−4τ³ + 7τ⁴ − 3τ⁵)
        pos = (
            self._p[i]
            + dp * (10 * t3 - 15 * t4 + 6 * t5)
            + h * v0 * (tau - 6 * t3 + 8 * t4 - 3 * t5)
            + h * v1 * (-4 * t3 + 7 * t4 - 3 * t5)
        )
        # dp/dt = Δp·30τ²(1 − τ)²/h + v_i·(1 − 18τ² + 32τ³ − 15τ⁴) + v_{i+1}·(−12τ² + 28τ³ − 15τ⁴)
        vel = (
            dp * 30 * t2 * (1 - tau) ** 2 / h
            + v0 * (1 - 18 * t2 + 32 * t3 - 15 * t4)
            + v1 * (-12 * t2 + 28 * t3 - 15 * t4)
        )
        outside = (t <= knots[0]) | (t >= knots[-1])
        vel = np.where(outside, 0.0, vel)
        return pos, vel


def random_reference(rng: np.random.Generator, cfg: ReferenceConfig) -> ReferenceTrajectory:
    """Draw one participant's reference: rest, a monotone opening with speed changes, rest.

    The motion (``duration_s`` drawn from its range) is split into 1 + k segments, k drawn from
    0..``max_via_points``; each via-point is a pause (velocity 0, held for a drawn ``pause_s``)
    with ``pause_probability``, otherwise the reference passes it at a drawn fraction of the
    slower neighbouring segment's mean speed. The splits of distance and time are drawn
    independently (so segments differ in speed) until no segment is faster on average than
    ``max_mean_speed_m_s``; after ``_MAX_DRAWS`` failures the reference is one smooth opening.

    Args:
        rng: the participant's random generator.
        cfg: the ranges.

    Returns:
        A reference that starts at 0 at rest, ends at rest at ``full_opening_m`` and never
        decreases.
    """
    length = cfg.full_opening_m
    start = float(rng.uniform(*cfg.start_s))
    duration = float(rng.uniform(*cfg.duration_s))
    n_via = int(rng.integers(0, cfg.max_via_points + 1))
    pauses = rng.random(n_via) < cfg.pause_probability
    pause_s = np.where(pauses, rng.uniform(*cfg.pause_s, size=n_via), 0.0)
    moving_s = duration - float(pause_s.sum())
    alpha = np.full(n_via + 1, _DIRICHLET_CONCENTRATION)
    for _ in range(_MAX_DRAWS):
        dist = length * rng.dirichlet(alpha)
        time = moving_s * rng.dirichlet(alpha)
        slopes = dist / time
        if slopes.max() <= cfg.max_mean_speed_m_s:
            break
    else:
        n_via, pause_s = 0, np.zeros(0)
        dist, time = np.array([length]), np.array([duration])
        slopes = dist / time
    fractions = rng.uniform(*cfg.via_speed_fraction, size=n_via)
    times, positions, velocities = [0.0], [0.0], [0.0]
    if start > 0.0:
        times.append(start)
        positions.append(0.0)
        velocities.append(0.0)
    t, p = start, 0.0
    for i in range(n_via + 1):
        t += float(time[i])
        p = length if i == n_via else p + float(dist[i])
        if i == n_via:
            v = 0.0
        elif pause_s[i] > 0.0:
            v = 0.0
        else:
            v = float(fractions[i]) * float(min(slopes[i], slopes[i + 1]))
        times.append(t)
        positions.append(p)
        velocities.append(v)
        if i < n_via and pause_s[i] > 0.0:
            t += float(pause_s[i])
            times.append(t)
            positions.append(p)
            velocities.append(0.0)
    if not math.isclose(times[-1], start + duration, abs_tol=1e-9):  # pragma: no cover
        raise AssertionError(f"reference ends at {times[-1]}, expected {start + duration}")
    return ReferenceTrajectory(times, positions, velocities)
