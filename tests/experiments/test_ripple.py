import math

import numpy as np
import pytest

from telerehab.errors import ConfigError
from telerehab.experiments.ripple import velocity_ripple_m_s

DT = 0.001


def test_a_fast_oscillation_on_a_slow_motion_is_its_rms() -> None:
    t = np.arange(0.0, 4.0, DT)
    slow = 0.05 * np.sin(2 * np.pi * 0.25 * t) ** 2 + 0.02  # always moving, 0.02-0.07 m/s
    fast = 0.004 * np.sin(2 * np.pi * 100.0 * t)
    assert velocity_ripple_m_s(slow, DT) < 1e-4
    assert velocity_ripple_m_s(slow + fast, DT) == pytest.approx(0.004 / math.sqrt(2), rel=0.03)


def test_only_the_moving_part_counts() -> None:
    t = np.arange(0.0, 3.0, DT)
    bell = np.where((t > 1.0) & (t < 2.0), 0.05 * np.sin(np.pi * (t - 1.0)) ** 2, 0.0)
    rng = np.random.default_rng(0)
    jitter = np.where(bell == 0.0, 0.003 * rng.standard_normal(t.size), 0.0)
    # jitter at rest (smoothed speed ~0.4 mm/s, below 5 mm/s) is not ripple
    assert velocity_ripple_m_s(bell + jitter, DT) < 2e-4
    assert math.isnan(velocity_ripple_m_s(jitter, DT))
    assert math.isnan(velocity_ripple_m_s(np.ones(10), DT))


def test_bad_arguments_are_refused() -> None:
    with pytest.raises(ConfigError, match="dt_s"):
        velocity_ripple_m_s(np.zeros(100), 0.0)
    with pytest.raises(ConfigError, match="one-dimensional"):
        velocity_ripple_m_s(np.zeros((10, 10)), DT)
