"""Fit a Gaussian mixture to data: :func:`fit_gmm` and its detailed outcome :class:`GMMFit`."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from telerehab.learning.em import (
    Standardiser,
    ZFit,
    check_hyper,
    fit_z,
    standardiser,
    validate_data,
)
from telerehab.learning.gaussian_mixture import GaussianMixtureModel
from telerehab.learning.model_selection import bic


@dataclass(frozen=True, eq=False)
class GMMFit:
    """Outcome of :func:`fit_gmm_detailed`.

    Attributes:
        model: the best model over the restarts, in the units of the data.
        mean_log_likelihood: average log p(x_n) of the training points under ``model``, in nats
            per point (original units).
        n_iter: EM iterations of the kept restart.
        converged: whether the kept restart met the relative tolerance before ``max_iter``.
        restart_mean_log_likelihoods: final mean log-likelihood of each restart, original units.
        n_points: number of training points N.
    """

    model: GaussianMixtureModel
    mean_log_likelihood: float
    n_iter: int
    converged: bool
    restart_mean_log_likelihoods: tuple[float, ...]
    n_points: int

    @property
    def bic(self) -> float:
        """Bayesian information criterion −2 ln L + p ln N of the fit (lower is better)."""
        return bic(
            self.mean_log_likelihood, self.n_points, self.model.n_components, self.model.n_dims
        )


def _to_original(zfit: ZFit, std: Standardiser) -> tuple[NDArray[np.float64], ...]:
    means = std.offset + zfit.means * std.scale  # μ_x = o + s ⊙ μ_z
    covs = zfit.covariances * (std.scale[:, None] * std.scale[None, :])  # Σ_x = S Σ_z S
    covs = 0.5 * (covs + np.swapaxes(covs, 1, 2))
    return zfit.priors / zfit.priors.sum(), means, covs


def fit_gmm_detailed(
    X: ArrayLike,
    n_components: int,
    rng: np.random.Generator,
    *,
    restarts: int = 3,
    reg_rel: float = 1e-4,
    tol_rel: float = 1e-6,
    max_iter: int = 500,
    dim_names: Sequence[str],
    units: Sequence[str],
) -> GMMFit:
    """Fit a GMM by EM and report the log-likelihood, iterations and convergence.

    Same arguments and raises as :func:`fit_gmm`.

    Returns:
        The :class:`GMMFit` of the best restart.
    """
    check_hyper(n_components, restarts, reg_rel, tol_rel, max_iter)
    x = validate_data(X, n_components)
    std = standardiser(x)
    z = (x - std.offset) / std.scale
    zfit = fit_z(z, n_components, rng, restarts, reg_rel, tol_rel, max_iter)
    priors, means, covs = _to_original(zfit, std)
    model = GaussianMixtureModel(priors, means, covs, tuple(dim_names), tuple(units))
    shift = std.log_jacobian
    return GMMFit(
        model=model,
        mean_log_likelihood=zfit.mean_ll_z - shift,
        n_iter=zfit.n_iter,
        converged=zfit.converged,
        restart_mean_log_likelihoods=tuple(v - shift for v in zfit.restart_ll_z),
        n_points=int(x.shape[0]),
    )


def fit_gmm(
    X: ArrayLike,
    n_components: int,
    rng: np.random.Generator,
    *,
    restarts: int = 3,
    reg_rel: float = 1e-4,
    tol_rel: float = 1e-6,
    max_iter: int = 500,
    dim_names: Sequence[str],
    units: Sequence[str],
) -> GaussianMixtureModel:
    """Fit a Gaussian mixture to data by expectation-maximisation, robustly.

    EM runs on standardised data with a covariance floor relative to each dimension's variance,
    from several k-means++ restarts, accelerated by SQUAREM; the result does not depend on the
    units of ``X``. The algorithm and why each part is there: ``docs/learning.md``.

    Args:
        X: training points, shape (N, D), N ≥ max(2, n_components), finite, no constant column.
        n_components: number of components K ≥ 1.
        rng: random generator for the k-means++ seeding.
        restarts: independent initialisations, ≥ 1.
        reg_rel: covariance floor relative to each dimension's variance, in (0, 1).
        tol_rel: relative tolerance on the log-likelihood change, in (0, 1).
        max_iter: maximum EM steps (E + M passes) per restart, screening and continuation
            together.
        dim_names: name of each of the D dimensions.
        units: unit of each of the D dimensions.

    Returns:
        The fitted :class:`GaussianMixtureModel` in the units of ``X``.

    Raises:
        ConfigError: a hyper-parameter is out of range.
        TrainingDataError: ``X`` has the wrong shape, non-finite values, too few points or a
            constant column.
        InvalidModelError: ``dim_names``/``units`` do not match D.
    """
    return fit_gmm_detailed(
        X,
        n_components,
        rng,
        restarts=restarts,
        reg_rel=reg_rel,
        tol_rel=tol_rel,
        max_iter=max_iter,
        dim_names=dim_names,
        units=units,
    ).model
