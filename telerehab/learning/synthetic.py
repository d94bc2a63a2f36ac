"""Synthetic minimum-jerk demonstrations of a 1-DOF reach, for benchmarks and tests."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from telerehab.errors import ConfigError


@dataclass(frozen=True, eq=False)
class SyntheticDemos:
    """Demonstrations sampled at a fixed rate.

    Attributes:
        times_s: per demonstration, sample times from 0, shape (T_i,), in [s].
        positions_m: per demonstration, positions, shape (T_i,), in [m].
        velocities_m_s: per demonstration, velocities, shape (T_i,), in [m/s].
    """

    times_s: tuple[NDArray[np.float64], ...]
    positions_m: tuple[NDArray[np.float64], ...]
    velocities_m_s: tuple[NDArray[np.float64], ...]


def minimum_jerk_demos(
    rng: np.random.Generator,
    *,
    n_demos: int = 5,
    start_m: float = 0.0,
    goal_m: float = 0.3,
    goal_spread_m: float = 0.01,
    duration_s: float = 3.0,
    duration_spread_s: float = 0.3,
    rate_hz: float = 100.0,
    noise_m: float = 2e-4,
    noise_m_s: float = 2e-3,
) -> SyntheticDemos:
    """Minimum-jerk reaches x(τ) = x₀ + (x_g − x₀)(10τ³ − 15τ⁴ + 6τ⁵), τ = t / T, with noise.

    Each demonstration draws its own goal x_g ~ U(goal ± goal_spread) and duration
    T ~ U(duration ± duration_spread), like a therapist who stops at slightly different places.

    Args:
        rng: random generator.
        n_demos: number of demonstrations, ≥ 1.
        start_m: start position x₀ in [m].
        goal_m: mean goal in [m].
        goal_spread_m: half-width of the uniform goal spread in [m].
        duration_s: mean duration in [s].
        duration_spread_s: half-width of the uniform duration spread in [s].
        rate_hz: sample rate in [Hz].
        noise_m: standard deviation of the position noise in [m].
        noise_m_s: standard deviation of the velocity noise in [m/s].

    Returns:
        The demonstrations, each sampled uniformly on [0, T_i] inclusive, at ≈ ``rate_hz``.

    Raises:
        ConfigError: a count, duration or rate is not positive.
    """
    if n_demos < 1 or rate_hz <= 0.0 or duration_s - duration_spread_s <= 0.0:
        raise ConfigError(
            f"need n_demos ≥ 1, rate_hz > 0, duration_s > duration_spread_s; got {n_demos}, "
            f"{rate_hz}, {duration_s}, {duration_spread_s}"
        )
    times, positions, velocities = [], [], []
    for _ in range(n_demos):
        goal = goal_m + rng.uniform(-goal_spread_m, goal_spread_m)
        dur = duration_s + rng.uniform(-duration_spread_s, duration_spread_s)
        t = np.linspace(0.0, dur, int(round(dur * rate_hz)) + 1)  # ends exactly at T
        tau = np.clip(t / dur, 0.0, 1.0)
        amp = goal - start_m
        x = start_m + amp * (10 * tau**3 - 15 * tau**4 + 6 * tau**5)
        v = amp / dur * (30 * tau**2 - 60 * tau**3 + 30 * tau**4)  # dx/dt
        times.append(t)
        positions.append(x + rng.normal(0.0, noise_m, size=t.shape))
        velocities.append(v + rng.normal(0.0, noise_m_s, size=t.shape))
    return SyntheticDemos(tuple(times), tuple(positions), tuple(velocities))
