import numpy as np
import pytest
from scipy.stats import multivariate_normal

from telerehab.errors import ConfigError, ModelFileError
from telerehab.learning.errors import InvalidModelError, TrainingDataError
from telerehab.learning.gaussian_mixture import GaussianMixtureModel
from telerehab.learning.gmm_fit import fit_gmm, fit_gmm_detailed
from telerehab.learning.model_selection import bic, n_free_parameters, select_n_components

from .conftest import RandomModel, sample_mixture

NAMES = ("position", "velocity")
UNITS = ("m", "m/s")

TRUE = GaussianMixtureModel(
    np.array([0.35, 0.65]),
    np.array([[0.0, 0.0], [4.0, 2.5]]),
    np.array([[[1.0, 0.6], [0.6, 0.8]], [[0.3, -0.1], [-0.1, 0.2]]]),
    NAMES,
    UNITS,
)


def _matched(fit: GaussianMixtureModel) -> GaussianMixtureModel:
    order = np.argsort(fit.means[:, 0])
    return GaussianMixtureModel(
        fit.priors[order], fit.means[order], fit.covariances[order], fit.dim_names, fit.units
    )


def valid_args() -> dict:
    return {
        "priors": np.array([0.5, 0.5]),
        "means": np.zeros((2, 2)),
        "covariances": np.array([np.eye(2), np.eye(2)]),
        "dim_names": NAMES,
        "units": UNITS,
    }


def test_value_object_is_read_only_copy() -> None:
    args = valid_args()
    model = GaussianMixtureModel(**args)
    args["means"][0, 0] = 99.0
    assert model.means[0, 0] == 0.0
    with pytest.raises(ValueError):
        model.priors[0] = 1.0
    with pytest.raises(AttributeError):
        model.priors = np.ones(2)  # type: ignore[misc]
    assert model.n_components == 2 and model.n_dims == 2
    assert model.dim_index("velocity") == 1
    with pytest.raises(ConfigError, match="Available dimension names: position, velocity"):
        model.dim_index("force")


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"priors": np.array([0.5, 0.6])}, "sum to"),
        ({"priors": np.array([1.0, 0.0])}, "prior of component 1"),
        ({"priors": np.array([[0.5, 0.5]])}, r"priors must have shape \(K,\)"),
        ({"means": np.zeros((3, 2))}, r"means must have shape \(K, D\) = \(2, D\)"),
        ({"covariances": np.ones((2, 2, 3))}, r"covariances must have shape"),
        ({"means": np.array([[0.0, np.nan], [0.0, 0.0]])}, "non-finite.*component 0"),
        (
            {"covariances": np.array([np.eye(2), [[1.0, 0.5], [0.4, 1.0]]])},
            "component 1 is not symmetric",
        ),
        (
            {"covariances": np.array([[[1.0, 2.0], [2.0, 1.0]], np.eye(2)])},
            "component 0 is not positive definite",
        ),
        (
            {"covariances": np.array([np.eye(2), [[1.0, 1.0 - 1e-14], [1.0 - 1e-14, 1.0]]])},
            "component 1 is numerically singular",
        ),
        ({"dim_names": ("position",)}, "dim_names must have 2 entries"),
        ({"dim_names": ("a", "a")}, "unique"),
        ({"units": ("m", "")}, r"units\[1\] must be a non-empty string"),
        ({"priors": np.array(["a", "b"])}, "not a real numeric array"),
    ],
)
def test_validation_names_component_and_problem(change: dict, message: str) -> None:
    args = valid_args() | change
    with pytest.raises(InvalidModelError, match=message) as info:
        GaussianMixtureModel(**args)
    assert isinstance(info.value, ModelFileError) and isinstance(info.value, ValueError)


def test_log_pdf_matches_scipy(random_model: RandomModel, rng) -> None:
    model = random_model(4, 3)
    x = sample_mixture(model, 200, rng)
    ref = np.log(
        sum(
            model.priors[k] * multivariate_normal(model.means[k], model.covariances[k]).pdf(x)
            for k in range(4)
        )
    )
    np.testing.assert_allclose(model.log_pdf(x), ref, rtol=1e-11, atol=1e-11)


def test_fit_recovers_known_two_component_mixture(rng) -> None:
    x = sample_mixture(TRUE, 20_000, rng)
    fit = fit_gmm_detailed(x, 2, rng, dim_names=NAMES, units=UNITS)
    model = _matched(fit.model)
    assert fit.converged
    np.testing.assert_allclose(model.priors, TRUE.priors, atol=0.015)
    np.testing.assert_allclose(model.means, TRUE.means, atol=0.04)
    np.testing.assert_allclose(model.covariances, TRUE.covariances, atol=0.05)
    assert model.dim_names == NAMES and model.units == UNITS
    np.testing.assert_allclose(fit.mean_log_likelihood, fit.model.log_pdf(x).mean(), rtol=1e-9)
    assert len(fit.restart_mean_log_likelihoods) == 3
    assert fit.mean_log_likelihood >= max(fit.restart_mean_log_likelihoods) - 1e-9
    np.testing.assert_allclose(fit.bic, bic(fit.mean_log_likelihood, 20_000, 2, 2), rtol=1e-12)


def test_fit_does_not_depend_on_units(rng) -> None:
    x = sample_mixture(TRUE, 5000, rng)
    scale = np.array([1e-3, 1e3])  # m → km, m/s → mm/s
    a = _matched(fit_gmm(x, 2, np.random.default_rng(5), dim_names=NAMES, units=UNITS))
    b = _matched(fit_gmm(x * scale, 2, np.random.default_rng(5), dim_names=NAMES, units=UNITS))
    np.testing.assert_allclose(b.priors, a.priors, rtol=1e-6)
    np.testing.assert_allclose(b.means, a.means * scale, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(
        b.covariances, a.covariances * np.outer(scale, scale), rtol=1e-5, atol=1e-12
    )


def test_fit_is_reproducible_with_the_same_seed(rng) -> None:
    x = sample_mixture(TRUE, 3000, rng)
    a = fit_gmm(x, 3, np.random.default_rng(1), dim_names=NAMES, units=UNITS)
    b = fit_gmm(x, 3, np.random.default_rng(1), dim_names=NAMES, units=UNITS)
    np.testing.assert_array_equal(a.means, b.means)
    np.testing.assert_array_equal(a.covariances, b.covariances)


def test_covariance_floor_is_relative_to_each_dimension(rng) -> None:
    # Points on a line: without the floor the covariance would be singular.
    t = rng.uniform(0.0, 1.0, 2000)
    x = np.column_stack([t, 1e3 * t])  # perfectly correlated, very different scales
    model = fit_gmm(x, 1, rng, reg_rel=1e-3, dim_names=NAMES, units=UNITS)
    var = x.var(axis=0)
    eig = np.linalg.eigvalsh(model.covariances[0] / np.sqrt(np.outer(var, var)))
    assert eig[0] >= 1e-3 * 0.999  # floor reg_rel × variance, in the standardised frame
    np.testing.assert_allclose(np.diag(model.covariances[0]), var * (1 + 1e-3), rtol=1e-6)


def test_fit_more_components_than_clusters_stays_valid(rng) -> None:
    x = np.repeat(rng.normal(size=(3, 2)), 50, axis=0)  # only 3 distinct points
    model = fit_gmm(x, 5, rng, dim_names=NAMES, units=UNITS)
    assert model.n_components == 5
    assert np.all(np.linalg.eigvalsh(model.covariances) > 0)


@pytest.mark.parametrize(
    ("x", "k", "message"),
    [
        (np.zeros(10), 1, r"shape \(N, D\)"),
        (np.array([[0.0, 1.0], [np.inf, 2.0], [1.0, 1.0]]), 1, "row 1, column 0"),
        (np.array([[0.0, 1.0], [1.0, 2.0]]), 3, "needs at least 3"),
        (np.column_stack([np.arange(10.0), np.full(10, 3.0)]), 1, "column 1 of X is constant"),
    ],
)
def test_bad_training_data(x, k, message, rng) -> None:
    with pytest.raises(TrainingDataError, match=message):
        fit_gmm(x, k, rng, dim_names=NAMES, units=UNITS)


@pytest.mark.parametrize(
    "kwargs",
    [{"restarts": 0}, {"reg_rel": 0.0}, {"tol_rel": 2.0}, {"max_iter": 0}],
)
def test_bad_hyper_parameters(kwargs, rng) -> None:
    x = sample_mixture(TRUE, 100, rng)
    with pytest.raises(ConfigError):
        fit_gmm(x, 2, rng, dim_names=NAMES, units=UNITS, **kwargs)
    with pytest.raises(ConfigError, match="n_components"):
        fit_gmm(x, 0, rng, dim_names=NAMES, units=UNITS)


def test_max_iter_reports_non_convergence(rng, caplog) -> None:
    x = sample_mixture(TRUE, 2000, rng)
    fit = fit_gmm_detailed(
        x, 4, rng, restarts=1, tol_rel=1e-12, max_iter=3, dim_names=NAMES, units=UNITS
    )
    assert not fit.converged and fit.n_iter <= 3
    assert "did not converge" in caplog.text


def test_free_parameters() -> None:
    assert n_free_parameters(1, 1) == 2
    assert n_free_parameters(3, 2) == 2 + 6 + 9


def test_bic_selects_the_true_number_of_components(rng) -> None:
    x = sample_mixture(TRUE, 4000, rng)
    demos = np.array_split(x, 4)
    sel = select_n_components(demos, [3, 1, 2, 4], rng, criterion="bic")
    assert sel.candidates == (1, 2, 3, 4)
    assert sel.n_components == 2
    assert sel.scores[1] == min(sel.scores)


def test_heldout_selection_uses_whole_demonstrations(rng) -> None:
    x = sample_mixture(TRUE, 4000, rng)
    demos = np.array_split(x, 4)
    sel = select_n_components(demos, [1, 2], rng, criterion="heldout")
    assert sel.criterion == "heldout" and sel.n_components == 2
    assert sel.scores[1] > sel.scores[0]
    # The score is a mean held-out log-likelihood per point: close to the true model's.
    np.testing.assert_allclose(sel.scores[1], TRUE.log_pdf(x).mean(), atol=0.05)


def test_selection_errors(rng) -> None:
    x = sample_mixture(TRUE, 200, rng)
    with pytest.raises(ConfigError, match="candidates"):
        select_n_components([x], [], rng)
    with pytest.raises(ConfigError, match="Available: bic, heldout"):
        select_n_components([x], [1], rng, criterion="aic")  # type: ignore[arg-type]
    with pytest.raises(TrainingDataError, match="at least 2 demonstrations"):
        select_n_components([x], [1], rng, criterion="heldout")
    with pytest.raises(TrainingDataError, match="one D"):
        select_n_components([x, x[:, :1]], [1], rng)
