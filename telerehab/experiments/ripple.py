"""Velocity ripple: the high-frequency part of a recorded velocity (issue 17, item 2).

The ripple is the RMS of the velocity about its centred moving average over ``window_s``
(50 ms by default), taken over the moving part of the trial only:

- the moving average is centred, over an odd number of samples n = 2·round(window_s / 2dt) + 1,
  and computed only where the whole window lies inside the record (the first and last n // 2
  samples have none and are left out);
- a sample belongs to the moving part when the |moving average| there is at least
  ``moving_threshold_m_s`` (5 mm/s by default): the drawer at rest, before the therapist
  starts and after the goal, contributes nothing, whatever it does there.

What is measured is std(v − MA_w(v)) with the mean of the residual kept in (it is ~0): the
content of the velocity above roughly 1 / window_s (20 Hz for 50 ms).
"""

from __future__ import annotations

import math
from typing import Final

import numpy as np
from numpy.typing import NDArray

from telerehab.errors import ConfigError
from telerehab.validation import check_number

__all__ = ["DEFAULT_MOVING_THRESHOLD_M_S", "DEFAULT_WINDOW_S", "velocity_ripple_m_s"]

DEFAULT_WINDOW_S: Final = 0.05
"""The moving-average window [s]: what is faster than ~1 / 50 ms counts as ripple."""
DEFAULT_MOVING_THRESHOLD_M_S: Final = 0.005
"""A sample is in the moving part when its smoothed speed is at least this [m/s]."""


def velocity_ripple_m_s(
    velocity_m_s: NDArray[np.floating],
    dt_s: float,
    window_s: float = DEFAULT_WINDOW_S,
    *,
    moving_threshold_m_s: float = DEFAULT_MOVING_THRESHOLD_M_S,
) -> float:
    """RMS of the velocity about its centred moving average, over the moving part [m/s].

    Args:
        velocity_m_s: the velocity, one sample per tick, shape (n,) [m/s].
        dt_s: the sample period [s].
        window_s: the moving average's window [s] (rounded to an odd number of samples ≥ 3).
        moving_threshold_m_s: smoothed speed from which a sample counts as moving [m/s].

    Returns:
        The ripple [m/s]; NaN when no sample is moving (or the record is shorter than the
        window).

    Raises:
        ConfigError: a period, window or threshold out of range, or a non-1-D input.
    """
    check_number("dt_s", dt_s, gt=0.0)
    check_number("window_s", window_s, gt=0.0)
    check_number("moving_threshold_m_s", moving_threshold_m_s, ge=0.0)
    v = np.asarray(velocity_m_s, dtype=float)
    if v.ndim != 1:
        raise ConfigError(f"velocity_m_s has shape {v.shape}: must be one-dimensional")
    half = max(1, round(window_s / (2.0 * dt_s)))
    n = 2 * half + 1
    if v.size < n:
        return math.nan
    smooth = np.convolve(v, np.full(n, 1.0 / n), mode="valid")  # centred on v[half:-half]
    residual = v[half : v.size - half] - smooth
    moving = np.abs(smooth) >= moving_threshold_m_s
    if not np.any(moving):
        return math.nan
    return float(np.std(residual[moving]))
