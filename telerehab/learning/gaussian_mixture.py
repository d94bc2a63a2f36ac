"""The Gaussian mixture value object: validated priors, means and covariances with named units.

Every model the package fits, loads or queries is one of these, so validation happens once, at
construction, and downstream code (GMR, ellipses, model files) can trust the arrays.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final

import numpy as np
from numpy.typing import ArrayLike, NDArray

from telerehab.errors import ConfigError
from telerehab.learning._logsumexp import normalise_log_weights
from telerehab.learning.errors import InvalidModelError, TrainingDataError

LOG_2PI: Final = math.log(2.0 * math.pi)
_PRIOR_SUM_TOL = 1e-9  # |Σ_k π_k − 1| allowed
_SYMMETRY_RTOL = 1e-9  # |Σ − Σᵀ|_max ≤ rtol · |Σ|_max
_MIN_CORR_EIGENVALUE = 1e-12  # smaller eigenvalue of a correlation matrix counts as singular


def _readonly_float_array(value: ArrayLike, name: str) -> NDArray[np.float64]:
    try:
        arr = np.array(value, dtype=np.float64, copy=True)
    except (TypeError, ValueError) as exc:
        raise InvalidModelError(f"{name} is not a real numeric array: {exc}") from exc
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class GaussianMixtureModel:
    """A validated Gaussian mixture p(ξ) = Σ_k π_k N(ξ; μ_k, Σ_k) over named dimensions with units.

    Arrays are copied to read-only float64 on construction. Equality is identity (numpy arrays
    have no single truth value); compare fields with ``np.testing`` when needed.

    Attributes:
        priors: mixing weights π_k, shape (K,), each > 0, summing to 1 (within 1e-9).
        means: component means μ_k, shape (K, D), in the units of ``units``.
        covariances: component covariances Σ_k, shape (K, D, D), symmetric positive definite,
            entry (i, j) in units[i]·units[j].
        dim_names: one unique non-empty name per dimension, length D (e.g. ``("position",
            "velocity")``).
        units: one non-empty unit string per dimension, length D (e.g. ``("m", "m/s")``; use
            ``"1"`` for a dimensionless quantity).

    Raises:
        InvalidModelError: (a ``ModelFileError``, hence a ``ValueError``) naming the array, the
            component and what is wrong.
    """

    priors: NDArray[np.float64]
    means: NDArray[np.float64]
    covariances: NDArray[np.float64]
    dim_names: tuple[str, ...]
    units: tuple[str, ...]

    def __post_init__(self) -> None:
        priors = _readonly_float_array(self.priors, "priors")
        means = _readonly_float_array(self.means, "means")
        covs = _readonly_float_array(self.covariances, "covariances")
        object.__setattr__(self, "priors", priors)
        object.__setattr__(self, "means", means)
        object.__setattr__(self, "covariances", covs)
        object.__setattr__(self, "dim_names", tuple(self.dim_names))
        object.__setattr__(self, "units", tuple(self.units))

        if priors.ndim != 1 or priors.shape[0] < 1:
            raise InvalidModelError(f"priors must have shape (K,) with K ≥ 1, got {priors.shape}")
        k = priors.shape[0]
        if means.ndim != 2 or means.shape[0] != k or means.shape[1] < 1:
            raise InvalidModelError(
                f"means must have shape (K, D) = ({k}, D) with D ≥ 1, got {means.shape}"
            )
        d = means.shape[1]
        if covs.shape != (k, d, d):
            raise InvalidModelError(
                f"covariances must have shape (K, D, D) = ({k}, {d}, {d}), got {covs.shape}"
            )
        for name, arr in (("priors", priors), ("means", means), ("covariances", covs)):
            bad = np.argwhere(~np.isfinite(arr))
            if bad.size:
                raise InvalidModelError(
                    f"{name} has {len(bad)} non-finite value(s), first at index "
                    f"{tuple(int(i) for i in bad[0])} (component {int(bad[0][0])})"
                )
        _check_names(self.dim_names, "dim_names", d)
        _check_names(self.units, "units", d)
        if len(set(self.dim_names)) != d:
            raise InvalidModelError(f"dim_names must be unique, got {self.dim_names}")

        nonpos = np.flatnonzero(priors <= 0.0)
        if nonpos.size:
            raise InvalidModelError(
                f"prior of component {int(nonpos[0])} is {priors[nonpos[0]]!r}; priors must be > 0"
            )
        total = float(priors.sum())
        if abs(total - 1.0) > _PRIOR_SUM_TOL:
            raise InvalidModelError(
                f"priors sum to {total!r}, not 1 (tolerance {_PRIOR_SUM_TOL:g})"
            )

        scale = np.abs(covs).max(axis=(1, 2))  # (K,)
        asym = np.abs(covs - np.swapaxes(covs, 1, 2)).max(axis=(1, 2))  # (K,)
        bad_sym = np.flatnonzero(asym > _SYMMETRY_RTOL * scale)
        if bad_sym.size:
            j = int(bad_sym[0])
            raise InvalidModelError(
                f"covariance of component {j} is not symmetric: max |Σ − Σᵀ| = {asym[j]:.3g} "
                f"for max |Σ| = {scale[j]:.3g} (relative tolerance {_SYMMETRY_RTOL:g})"
            )
        diag = np.diagonal(covs, axis1=1, axis2=2)  # (K, D)
        for j in range(k):
            if not np.all(diag[j] > 0.0):
                i = int(np.argmin(diag[j]))
                raise InvalidModelError(
                    f"covariance of component {j} is not positive definite: variance of "
                    f"dimension {i} ({self.dim_names[i]}) is {diag[j, i]:.3g}"
                )
        # Definiteness on the correlation matrix C = D^-½ Σ D^-½ (unit-free, eigenvalues in
        # (0, D]), so a model in km and mm/s is judged like the same model in m and m/s.
        inv_sd = 1.0 / np.sqrt(diag)
        corr = covs * inv_sd[:, :, None] * inv_sd[:, None, :]
        eig = np.linalg.eigvalsh(corr)  # (K, D), ascending
        for j in range(k):
            lo = float(eig[j, 0])
            if not lo > 0.0:
                raise InvalidModelError(
                    f"covariance of component {j} is not positive definite: smallest "
                    f"eigenvalue of its correlation matrix is {lo:.3g}"
                )
            if lo < _MIN_CORR_EIGENVALUE:
                raise InvalidModelError(
                    f"covariance of component {j} is numerically singular: smallest "
                    f"eigenvalue of its correlation matrix is {lo:.3g} < {_MIN_CORR_EIGENVALUE:g}"
                )

    @property
    def n_components(self) -> int:
        """Number of components K."""
        return int(self.priors.shape[0])

    @property
    def n_dims(self) -> int:
        """Number of dimensions D."""
        return int(self.means.shape[1])

    def dim_index(self, name: str) -> int:
        """Index of a dimension by name.

        Args:
            name: one of ``dim_names``.

        Returns:
            The index in [0, D).

        Raises:
            ConfigError: unknown name; the message lists the available names.
        """
        try:
            return self.dim_names.index(name)
        except ValueError:
            raise ConfigError(
                f"unknown dimension {name!r}. "
                f"Available dimension names: {', '.join(self.dim_names)}"
            ) from None

    def log_pdf(self, X: ArrayLike) -> NDArray[np.float64]:
        """Log density of the mixture at each row of ``X``.

        Args:
            X: points, shape (N, D), in the model's units.

        Returns:
            log p(x_n) = log Σ_k π_k N(x_n; μ_k, Σ_k), shape (N,), in nats (density in the
            inverse product of the units).

        Raises:
            TrainingDataError: ``X`` is not (N, D).
        """
        x = np.asarray(X, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != self.n_dims:
            raise TrainingDataError(f"X must have shape (N, {self.n_dims}), got {x.shape}")
        log_w = component_log_densities(x, self.means, self.covariances)
        log_w += np.log(self.priors)[:, None]
        lse, _ = normalise_log_weights(log_w)
        return lse


def _check_names(names: tuple[str, ...], field: str, d: int) -> None:
    if len(names) != d:
        raise InvalidModelError(f"{field} must have {d} entries (one per dimension), got {names}")
    for i, n in enumerate(names):
        if not isinstance(n, str) or not n:
            raise InvalidModelError(f"{field}[{i}] must be a non-empty string, got {n!r}")


def component_log_densities(
    X: NDArray[np.float64], means: NDArray[np.float64], covariances: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Log density of every point under every component, through Cholesky factors (stable).

    Args:
        X: points, shape (N, D).
        means: μ_k, shape (K, D).
        covariances: Σ_k, shape (K, D, D), positive definite.

    Returns:
        log N(x_n; μ_k, Σ_k), shape (K, N).
    """
    n, d = X.shape
    k = means.shape[0]
    chol = np.linalg.cholesky(covariances)  # Σ_k = L_k L_kᵀ, (K, D, D)
    chol_inv = np.linalg.inv(chol)  # L_k⁻¹, (K, D, D)
    half_logdet = np.log(np.diagonal(chol, axis1=1, axis2=2)).sum(axis=1)  # ½ log|Σ_k|, (K,)
    out = np.empty((k, n))
    for j in range(k):
        y = (X - means[j]) @ chol_inv[j].T  # y = L⁻¹ (x − μ), (N, D)
        out[j] = -0.5 * np.einsum("nd,nd->n", y, y) - half_logdet[j] - 0.5 * d * LOG_2PI
    return out
