import numpy as np
import pytest

from telerehab.errors import ConfigError
from telerehab.learning.encodings import state_based
from telerehab.learning.errors import QueryError, TrainingDataError
from telerehab.learning.gmm_fit import fit_gmm
from telerehab.learning.gmr import GMR
from telerehab.learning.stable_velocity_policy import StableBlendConfig, StableVelocityPolicy
from telerehab.learning.synthetic import SyntheticDemos, minimum_jerk_demos

DT_S = 1e-3  # the 1 kHz control tick
TOL_M = 1e-3


def _setup(sign: float, seed: int) -> tuple[SyntheticDemos, GMR, StableVelocityPolicy]:
    rng = np.random.default_rng(seed)
    demos = minimum_jerk_demos(
        rng, n_demos=5, start_m=0.0, goal_m=sign * 0.3, goal_spread_m=0.01, rate_hz=200.0
    )
    enc = state_based(demos.positions_m, demos.velocities_m_s)
    model = fit_gmm(enc.data, 8, rng, dim_names=enc.dim_names, units=enc.units)
    gmr = GMR.from_names(model, ["position"], ["velocity"])
    return demos, gmr, StableVelocityPolicy.from_demonstrations(gmr, demos.positions_m)


@pytest.fixture(scope="module")
def opening() -> tuple[SyntheticDemos, GMR, StableVelocityPolicy]:
    return _setup(+1.0, 11)


@pytest.fixture(scope="module", params=[+1.0, -1.0], ids=["opening", "closing"])
def both(request) -> tuple[SyntheticDemos, GMR, StableVelocityPolicy]:
    return _setup(request.param, 12)


def test_goal_and_start_come_from_the_demonstrations(opening) -> None:
    demos, _, policy = opening
    np.testing.assert_allclose(
        policy.goal_m, np.mean([p[-1] for p in demos.positions_m]), rtol=1e-12
    )
    np.testing.assert_allclose(
        policy.start_m, np.mean([p[0] for p in demos.positions_m]), rtol=1e-12
    )
    assert policy.direction == 1.0
    np.testing.assert_allclose(
        policy.blend_distance_m, 0.1 * abs(policy.goal_m - policy.start_m), rtol=1e-12
    )
    assert policy.min_speed_m_s > 0.0 and policy.gain_per_s == 2.0


def test_goal_is_the_only_equilibrium_and_velocity_points_at_it(both) -> None:
    _, _, policy = both
    lo = min(policy.start_m, policy.goal_m) - 0.1
    hi = max(policy.start_m, policy.goal_m) + 0.1
    x = np.concatenate([np.linspace(lo, hi, 20001), policy.goal_m + np.geomspace(1e-9, 1e-3, 50)])
    x = np.concatenate([x, 2 * policy.goal_m - x[-50:]])
    v = policy.velocity_batch(x)
    off_goal = x != policy.goal_m
    assert np.all(np.sign(v[off_goal]) == np.sign(policy.goal_m - x[off_goal]))
    assert policy.velocity(policy.goal_m) == 0.0
    # Near the goal the attractor dominates: v ≈ −k (x − x_g).
    near = np.abs(x - policy.goal_m) < 1e-6
    np.testing.assert_allclose(
        v[near], -policy.gain_per_s * (x[near] - policy.goal_m), rtol=1e-3, atol=1e-12
    )


def test_scalar_and_batch_agree(opening) -> None:
    _, gmr, policy = opening
    x = np.linspace(-0.05, 0.4, 500)
    batch = policy.velocity_batch(x)
    one = np.array([policy.velocity(float(xi)) for xi in x])
    np.testing.assert_allclose(one, batch, rtol=1e-10, atol=1e-14)
    v, var = policy.velocity_and_variance(0.1)
    np.testing.assert_allclose(var, gmr.predict_one(0.1)[1], rtol=0)


def test_far_from_goal_it_is_the_demonstrated_velocity(opening) -> None:
    _, gmr, policy = opening
    x = np.linspace(0.05, policy.goal_m - 1.5 * policy.blend_distance_m, 200)
    v_gmr = gmr.predict(x[:, None])[0][:, 0]
    fast = v_gmr > policy.min_speed_m_s
    assert fast.sum() > 150
    np.testing.assert_allclose(policy.velocity_batch(x)[fast], v_gmr[fast], rtol=1e-12)


@pytest.mark.parametrize("offset_m", [-0.03, -0.01, 0.0, 0.01, 0.05, 0.15, 0.25])
def test_rollouts_from_perturbed_starts_stop_at_the_goal(both, offset_m: float) -> None:
    _, _, policy = both
    s = policy.direction
    x0 = policy.start_m + s * offset_m
    path = policy.rollout(x0, DT_S, 12_000)
    assert abs(path[-1] - policy.goal_m) <= TOL_M
    overshoot = s * (path - policy.goal_m)  # > 0 means past the goal
    assert overshoot.max() <= TOL_M
    assert overshoot.max() <= 0.0  # in fact it never crosses
    assert np.all(s * np.diff(path) >= 0.0)  # monotone towards the goal
    lyapunov = (path - policy.goal_m) ** 2
    assert np.all(np.diff(lyapunov) <= 0.0)


@pytest.mark.parametrize("past_m", [0.002, 0.02, 0.1])
def test_rollouts_from_past_the_goal_come_back_without_crossing(both, past_m: float) -> None:
    _, _, policy = both
    s = policy.direction
    path = policy.rollout(policy.goal_m + s * past_m, DT_S, 6_000)
    assert abs(path[-1] - policy.goal_m) <= TOL_M
    assert np.all(s * (path - policy.goal_m) >= 0.0)
    assert np.all(s * np.diff(path) <= 0.0)


def test_plain_gmr_runs_past_the_goal(opening) -> None:
    # Why the policy exists (references.md §5): the same GMR without the blend overshoots.
    _, gmr, policy = opening
    x = policy.start_m
    furthest = x
    for _ in range(12_000):
        x += DT_S * gmr.predict_one(x)[0]
        furthest = max(furthest, x)
    assert furthest - policy.goal_m > TOL_M


def test_configuration_errors(opening) -> None:
    demos, gmr, _ = opening
    with pytest.raises(ConfigError, match="gain_per_s"):
        StableBlendConfig(gain_per_s=0.0)
    with pytest.raises(ConfigError, match="blend_fraction"):
        StableBlendConfig(blend_fraction=1.5)
    with pytest.raises(ConfigError, match="min_speed_fraction"):
        StableBlendConfig(min_speed_fraction=0.0)
    kwargs = {"gain_per_s": 1.0, "blend_distance_m": 0.01, "min_speed_m_s": 0.01}
    with pytest.raises(ConfigError, match="no direction"):
        StableVelocityPolicy(gmr, goal_m=0.3, start_m=0.3, **kwargs)
    with pytest.raises(ConfigError, match="blend_distance_m must be > 0"):
        StableVelocityPolicy(gmr, goal_m=0.3, start_m=0.0, **(kwargs | {"blend_distance_m": 0}))
    with pytest.raises(TrainingDataError, match="same place"):
        StableVelocityPolicy.from_demonstrations(gmr, [np.array([0.1, 0.2, 0.1])])
    with pytest.raises(TrainingDataError, match="non-empty"):
        StableVelocityPolicy.from_demonstrations(gmr, [])
    policy = StableVelocityPolicy(gmr, goal_m=0.3, start_m=0.0, **kwargs)
    with pytest.raises(QueryError):
        policy.velocity(float("nan"))
    with pytest.raises(QueryError, match=r"shape \(M,\)"):
        policy.velocity_batch(np.zeros((3, 1)))
    with pytest.raises(ConfigError, match="dt_s"):
        policy.rollout(0.0, 0.0, 10)


def test_needs_one_dimensional_regression(random_model) -> None:
    model = random_model(3, 3)
    with pytest.raises(ConfigError, match="1-D in / 1-D out"):
        StableVelocityPolicy(
            GMR(model, [0], [1, 2]),
            goal_m=1.0,
            start_m=0.0,
            gain_per_s=1.0,
            blend_distance_m=0.1,
            min_speed_m_s=0.01,
        )
