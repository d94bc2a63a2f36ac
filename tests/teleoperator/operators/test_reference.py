"""The randomised reference: rest at 0, monotone opening, rest at the full opening, seeded."""

import numpy as np
import pytest

from telerehab.config.master import ReferenceConfig
from telerehab.errors import ConfigError
from telerehab.teleoperator.operators.reference import ReferenceTrajectory, random_reference

T = np.linspace(-1.0, 12.0, 13001)


@pytest.fixture
def refs(rng: np.random.Generator) -> list[ReferenceTrajectory]:
    return [random_reference(rng, ReferenceConfig()) for _ in range(200)]


def test_starts_at_rest_at_zero_and_ends_at_rest_fully_open(
    refs: list[ReferenceTrajectory],
) -> None:
    cfg = ReferenceConfig()
    for r in refs:
        p, v = r.sample(T)
        before = T <= r.knot_times_s[1]
        after = T >= r.end_s
        np.testing.assert_allclose(p[before], 0.0, atol=1e-15)
        np.testing.assert_allclose(v[before], 0.0, atol=1e-15)
        np.testing.assert_allclose(p[after], cfg.full_opening_m, atol=1e-12)
        np.testing.assert_allclose(v[after], 0.0, atol=1e-15)
        # the motion ends within the drawn start + duration
        assert cfg.start_s[0] + cfg.duration_s[0] <= r.end_s <= cfg.start_s[1] + cfg.duration_s[1]


def test_monotone_and_within_the_speed_cap(refs: list[ReferenceTrajectory]) -> None:
    cap = ReferenceConfig().max_mean_speed_m_s
    for r in refs:
        p, v = r.sample(T)
        assert np.diff(p).min() >= -1e-12
        assert v.min() >= -1e-12
        assert v.max() <= 1.875 * cap + 1e-9  # a minimum-jerk segment peaks at 1.875 × its mean


def test_references_differ_and_have_speed_changes(refs: list[ReferenceTrajectory]) -> None:
    ends = {round(r.end_s, 6) for r in refs}
    assert len(ends) == len(refs)
    n_knots = [r.knot_times_s.size for r in refs]
    assert min(n_knots) == 3 and max(n_knots) >= 5  # rest + opening, up to 2 via-points / pauses
    paused = [r for r in refs if np.any((np.diff(r.knot_positions_m) == 0)[1:])]
    assert paused  # some references pause part way


def test_velocity_is_the_derivative_of_position(refs: list[ReferenceTrajectory]) -> None:
    for r in refs[:20]:
        p, v = r.sample(T)
        np.testing.assert_allclose(np.gradient(p, T), v, atol=2e-4)


def test_scalar_path_matches_the_vectorised_one(refs: list[ReferenceTrajectory]) -> None:
    t = T[::7]
    for r in refs[:10]:
        p, v = r.sample(t)
        np.testing.assert_allclose([r.position_m(x) for x in t], p, rtol=0, atol=1e-14)
        np.testing.assert_allclose([r.velocity_m_s(x) for x in t], v, rtol=0, atol=1e-14)


def test_seeded_determinism() -> None:
    a = random_reference(np.random.default_rng(7), ReferenceConfig())
    b = random_reference(np.random.default_rng(7), ReferenceConfig())
    c = random_reference(np.random.default_rng(8), ReferenceConfig())
    np.testing.assert_array_equal(a.knot_times_s, b.knot_times_s)
    np.testing.assert_array_equal(a.knot_velocities_m_s, b.knot_velocities_m_s)
    assert not np.array_equal(a.knot_times_s, c.knot_times_s)


def test_single_segment_is_minimum_jerk() -> None:
    r = ReferenceTrajectory([0.0, 5.0], [0.0, 0.25], [0.0, 0.0])
    tau = np.linspace(0, 1, 101)
    p, v = r.sample(5.0 * tau)
    np.testing.assert_allclose(p, 0.25 * (10 * tau**3 - 15 * tau**4 + 6 * tau**5), atol=1e-15)
    assert r.velocity_m_s(2.5) == pytest.approx(1.875 * 0.25 / 5.0)


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (([0.0], [0.0], [0.0]), "length >= 2"),
        (([0.0, 1.0], [0.0, 0.2, 0.3], [0.0, 0.0]), "shapes"),
        (([0.0, 1.0, 1.0], [0.0, 0.1, 0.2], [0.0, 0.1, 0.0]), "strictly increasing"),
        (([0.0, 1.0], [0.0, float("nan")], [0.0, 0.0]), "positions must be finite"),
        (([0.0, 1.0], [0.0, 0.2], [0.0, 0.1]), "last knot velocities must be 0"),
    ],
)
def test_bad_knots_are_rejected(args: tuple[list[float], ...], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        ReferenceTrajectory(*args)


def test_infeasible_reference_ranges_are_rejected() -> None:
    with pytest.raises(ConfigError, match="duration_s"):
        ReferenceConfig(duration_s=(1.0, 2.0))
    with pytest.raises(ConfigError, match="low <= high"):
        ReferenceConfig(pause_s=(0.8, 0.3))
