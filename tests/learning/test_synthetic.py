import numpy as np
import pytest

from telerehab.errors import ConfigError
from telerehab.learning.synthetic import minimum_jerk_demos


def test_minimum_jerk_demos_without_noise(rng) -> None:
    d = minimum_jerk_demos(rng, n_demos=3, noise_m=0.0, noise_m_s=0.0, rate_hz=500.0)
    assert len(d.positions_m) == 3
    for t, x, v in zip(d.times_s, d.positions_m, d.velocities_m_s, strict=True):
        assert t[0] == 0.0 and x[0] == 0.0 and abs(v[0]) < 1e-12 and abs(v[-1]) < 1e-12
        assert 0.29 <= x[-1] <= 0.31 and 2.7 <= t[-1] <= 3.3
        np.testing.assert_allclose(np.gradient(x, t), v, atol=2e-3)  # v = dx/dt


def test_bad_arguments(rng) -> None:
    with pytest.raises(ConfigError):
        minimum_jerk_demos(rng, n_demos=0)
