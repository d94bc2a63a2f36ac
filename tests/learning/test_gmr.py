import math

import numpy as np
import pytest
from scipy.stats import multivariate_normal

from telerehab.errors import ConfigError
from telerehab.learning.errors import QueryError
from telerehab.learning.gaussian_mixture import GaussianMixtureModel
from telerehab.learning.gmr import GMR

from .conftest import RandomModel, sample_mixture

CASES = [(1, 2, 1), (3, 2, 1), (12, 2, 1), (4, 3, 1), (5, 3, 2), (3, 4, 2), (6, 5, 3), (2, 5, 1)]


def naive_gmr(model: GaussianMixtureModel, i_idx, o_idx, x):
    """Deliberately plain per-query, per-component GMR with explicit inverses and determinants."""
    weights, means, covs = [], [], []
    for k in range(model.n_components):
        mu, sig = model.means[k], model.covariances[k]
        s_ii = sig[np.ix_(i_idx, i_idx)]
        s_oi = sig[np.ix_(o_idx, i_idx)]
        s_oo = sig[np.ix_(o_idx, o_idx)]
        inv = np.linalg.inv(s_ii)
        dx = x - mu[i_idx]
        dens = math.exp(-0.5 * dx @ inv @ dx) / math.sqrt(
            (2 * math.pi) ** len(i_idx) * np.linalg.det(s_ii)
        )
        weights.append(model.priors[k] * dens)
        means.append(mu[o_idx] + s_oi @ inv @ dx)
        covs.append(s_oo - s_oi @ inv @ s_oi.T)
    h = np.array(weights) / sum(weights)
    mean = sum(hk * m for hk, m in zip(h, means, strict=True))
    second = sum(hk * (c + np.outer(m, m)) for hk, m, c in zip(h, means, covs, strict=True))
    return mean, second - np.outer(mean, mean)


def split(d: int, di: int) -> tuple[list[int], list[int]]:
    return list(range(di)), list(range(di, d))


@pytest.mark.parametrize(("k", "d", "di"), CASES)
def test_predict_matches_naive(k, d, di, random_model: RandomModel, rng) -> None:
    model = random_model(k, d)
    i_idx, o_idx = split(d, di)
    xq = sample_mixture(model, 40, rng)[:, i_idx]
    mean, cov = GMR(model, i_idx, o_idx).predict(xq)
    assert mean.shape == (40, d - di) and cov.shape == (40, d - di, d - di)
    for j in range(40):
        ref_mean, ref_cov = naive_gmr(model, i_idx, o_idx, xq[j])
        np.testing.assert_allclose(mean[j], ref_mean, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(cov[j], ref_cov, rtol=1e-10, atol=1e-10)


def test_inputs_need_not_come_first(random_model: RandomModel, rng) -> None:
    model = random_model(4, 4)
    i_idx, o_idx = [2, 0], [3, 1]
    xq = sample_mixture(model, 20, rng)[:, i_idx]
    mean, cov = GMR(model, i_idx, o_idx).predict(xq)
    for j in range(20):
        ref_mean, ref_cov = naive_gmr(model, i_idx, o_idx, xq[j])
        np.testing.assert_allclose(mean[j], ref_mean, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(cov[j], ref_cov, rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize(("k", "d", "di"), CASES)
def test_predict_matches_gmr_package(k, d, di, random_model: RandomModel, rng) -> None:
    gmr_pkg = pytest.importorskip("gmr")
    model = random_model(k, d)
    i_idx, o_idx = split(d, di)
    xq = sample_mixture(model, 25, rng)[:, i_idx]
    mean, cov = GMR(model, i_idx, o_idx).predict(xq)
    ref = gmr_pkg.GMM(
        n_components=k, priors=model.priors, means=model.means, covariances=model.covariances
    )
    np.testing.assert_allclose(mean, ref.predict(i_idx, xq), rtol=1e-10, atol=1e-10)
    for j in range(25):
        mvn = ref.condition(i_idx, xq[j]).to_mvn()
        np.testing.assert_allclose(mean[j], mvn.mean, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(cov[j], mvn.covariance, rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("k", [1, 2, 12])
def test_predict_one_equals_predict(k, random_model: RandomModel, rng) -> None:
    model = random_model(k, 2)
    gmr = GMR(model, [0], [1])
    xs = np.concatenate([sample_mixture(model, 300, rng)[:, 0], [-40.0, 55.0, 0.0]])
    mean, cov = gmr.predict(xs[:, None])
    one = np.array([gmr.predict_one(float(x)) for x in xs])
    np.testing.assert_allclose(one[:, 0], mean[:, 0], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(one[:, 1], cov[:, 0, 0], rtol=1e-10, atol=1e-12)


def test_scalar_batch_path_matches_general_path(random_model: RandomModel, rng) -> None:
    # The 1-D/1-D batch path is specialised; a 3-D model conditioned on one dim and read on
    # one dim goes through the general path: compare both on the same marginal model.
    model3 = random_model(5, 3)
    xq = sample_mixture(model3, 100, rng)[:, [0]]
    mean_gen, cov_gen = GMR(model3, [0], [1, 2]).predict(xq)
    sub = GaussianMixtureModel(
        model3.priors, model3.means[:, :2], model3.covariances[:, :2, :2], ("a", "b"), ("m", "m")
    )
    mean_1, cov_1 = GMR(sub, [0], [1]).predict(xq)
    np.testing.assert_allclose(mean_1[:, 0], mean_gen[:, 0], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(cov_1[:, 0, 0], cov_gen[:, 0, 0], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize(("k", "d", "di"), CASES)
def test_log_marginal_matches_scipy(k, d, di, random_model: RandomModel, rng) -> None:
    model = random_model(k, d)
    i_idx, o_idx = split(d, di)
    xq = sample_mixture(model, 50, rng)[:, i_idx]
    ref = np.log(
        sum(
            model.priors[j]
            * multivariate_normal(model.means[j, i_idx], model.covariances[j][np.ix_(i_idx, i_idx)])
            .pdf(xq)
            .reshape(-1)
            for j in range(k)
        )
    )
    np.testing.assert_allclose(
        GMR(model, i_idx, o_idx).log_marginal(xq), ref, rtol=1e-11, atol=1e-11
    )


def test_far_queries_stay_finite_and_flag_out_of_distribution(random_model: RandomModel) -> None:
    model = random_model(6, 2)
    gmr = GMR(model, [0], [1])
    xq = np.array([[-1e3], [0.0], [1e3]])
    mean, cov = gmr.predict(xq)
    assert np.all(np.isfinite(mean)) and np.all(np.isfinite(cov))
    assert np.all(cov[:, 0, 0] > 0.0)
    lm = gmr.log_marginal(xq)
    assert lm[0] < -1e4 and lm[2] < -1e4 and lm[1] > -20.0
    m1, v1 = gmr.predict_one(1e3)
    np.testing.assert_allclose([m1, v1], [mean[2, 0], cov[2, 0, 0]], rtol=1e-9)


def test_precomputed_constants(random_model: RandomModel) -> None:
    model = random_model(3, 3)
    gmr = GMR(model, [0, 2], [1])
    for k in range(3):
        s = model.covariances[k]
        s_ii = s[np.ix_([0, 2], [0, 2])]
        s_oi = s[np.ix_([1], [0, 2])]
        np.testing.assert_allclose(gmr.input_precisions[k], np.linalg.inv(s_ii), rtol=1e-12)
        np.testing.assert_allclose(
            gmr.regression_matrices[k], s_oi @ np.linalg.inv(s_ii), rtol=1e-12, atol=1e-14
        )
        np.testing.assert_allclose(
            gmr.conditional_covariances[k],
            s[1:2, 1:2] - s_oi @ np.linalg.inv(s_ii) @ s_oi.T,
            rtol=1e-12,
        )
    with pytest.raises(ValueError):
        gmr.regression_matrices[0, 0, 0] = 1.0  # read-only


def test_from_names_and_bad_dims(random_model: RandomModel) -> None:
    model = random_model(2, 3)
    gmr = GMR.from_names(model, ["x0"], ["x2"])
    assert gmr.input_dims == (0,) and gmr.output_dims == (2,)
    with pytest.raises(ConfigError, match="Available dimension names: x0, x1, x2"):
        GMR.from_names(model, ["position"], ["x1"])
    with pytest.raises(ConfigError, match="overlap"):
        GMR(model, [0, 1], [1])
    with pytest.raises(ConfigError, match="distinct indices"):
        GMR(model, [0], [3])
    with pytest.raises(ConfigError, match="must not be empty"):
        GMR(model, [], [1])


def test_query_errors(random_model: RandomModel) -> None:
    model = random_model(2, 3)
    gmr = GMR(model, [0], [1, 2])
    with pytest.raises(QueryError, match=r"shape \(M, 1\)"):
        gmr.predict(np.zeros((3, 2)))
    with pytest.raises(QueryError, match="row 1"):
        gmr.predict(np.array([[0.0], [np.nan]]))
    with pytest.raises(ConfigError, match="use predict"):
        gmr.predict_one(0.0)
    scalar = GMR(model, [0], [1])
    with pytest.raises(QueryError, match="not finite"):
        scalar.predict_one(math.inf)


def test_empty_batch(random_model: RandomModel) -> None:
    gmr = GMR(random_model(3, 2), [0], [1])
    mean, cov = gmr.predict(np.zeros((0, 1)))
    assert mean.shape == (0, 1) and cov.shape == (0, 1, 1)
    assert gmr.log_marginal(np.zeros((0, 1))).shape == (0,)


def test_batches_larger_than_one_chunk(random_model: RandomModel, rng) -> None:
    for d, di in ((2, 1), (3, 1)):
        model = random_model(4, d)
        gmr = GMR(model, list(range(di)), list(range(di, d)))
        xq = sample_mixture(model, 40_000, rng)[:, :di]
        mean, cov = gmr.predict(xq)
        m2, c2 = gmr.predict(xq[-100:])
        np.testing.assert_allclose(mean[-100:], m2, rtol=1e-13, atol=1e-14)
        np.testing.assert_allclose(cov[-100:], c2, rtol=1e-13, atol=1e-14)
        lm = gmr.log_marginal(xq)
        np.testing.assert_allclose(lm[-100:], gmr.log_marginal(xq[-100:]), rtol=1e-13)
