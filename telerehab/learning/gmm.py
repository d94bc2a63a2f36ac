"""Gaussian mixture value object, a robust EM fit and the choice of the number of components."""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from telerehab.errors import ConfigError
from telerehab.learning._logsumexp import normalise_log_weights
from telerehab.learning.errors import InvalidModelError, TrainingDataError

logger = logging.getLogger(__name__)

_LOG_2PI = math.log(2.0 * math.pi)
_PRIOR_SUM_TOL = 1e-9  # |Σ_k π_k − 1| allowed
_SYMMETRY_RTOL = 1e-9  # |Σ − Σᵀ|_max ≤ rtol · |Σ|_max
_MIN_CORR_EIGENVALUE = 1e-12  # smaller eigenvalue of a correlation matrix counts as singular
_KMEANS_ITERS = 20
_KMEANS_SAMPLE = 8192  # k-means seeding and Lloyd iterations run on at most this many points
_SCREEN_TOL_REL = 1e-4  # restarts are compared after EM to this tolerance, the best continues

SelectionCriterion = Literal["bic", "heldout"]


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
        out[j] = -0.5 * np.einsum("nd,nd->n", y, y) - half_logdet[j] - 0.5 * d * _LOG_2PI
    return out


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


@dataclass(frozen=True)
class _ZFit:
    priors: NDArray[np.float64]
    means: NDArray[np.float64]  # z-space
    covariances: NDArray[np.float64]  # z-space
    mean_ll_z: float
    n_iter: int
    converged: bool
    restart_ll_z: tuple[float, ...]


@dataclass(frozen=True)
class _Standardiser:
    """z = (x − offset) / scale per dimension; log p_x(x) = log p_z(z) − Σ_d log scale_d."""

    offset: NDArray[np.float64]  # (D,)
    scale: NDArray[np.float64]  # (D,)

    @property
    def log_jacobian(self) -> float:
        return float(np.log(self.scale).sum())


def _validate_data(X: ArrayLike, n_components: int) -> NDArray[np.float64]:
    try:
        x = np.asarray(X, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise TrainingDataError(f"X is not a real numeric array: {exc}") from exc
    if x.ndim != 2 or x.shape[1] < 1:
        raise TrainingDataError(f"X must have shape (N, D) with D ≥ 1, got {x.shape}")
    bad = np.argwhere(~np.isfinite(x))
    if bad.size:
        raise TrainingDataError(
            f"X has {len(bad)} non-finite value(s), first at row {int(bad[0][0])}, "
            f"column {int(bad[0][1])}"
        )
    n, d = x.shape
    if n < max(2, n_components):
        raise TrainingDataError(
            f"X has {n} point(s); fitting {n_components} component(s) needs at least "
            f"{max(2, n_components)}"
        )
    return x


def _check_hyper(
    n_components: int, restarts: int, reg_rel: float, tol_rel: float, max_iter: int
) -> None:
    if n_components < 1:
        raise ConfigError(f"n_components must be ≥ 1, got {n_components}")
    if restarts < 1:
        raise ConfigError(f"restarts must be ≥ 1, got {restarts}")
    if not 0.0 < reg_rel < 1.0:
        raise ConfigError(f"reg_rel must be in (0, 1), got {reg_rel}")
    if not 0.0 < tol_rel < 1.0:
        raise ConfigError(f"tol_rel must be in (0, 1), got {tol_rel}")
    if max_iter < 1:
        raise ConfigError(f"max_iter must be ≥ 1, got {max_iter}")


def _standardiser(x: NDArray[np.float64]) -> _Standardiser:
    offset = x.mean(axis=0)
    scale = x.std(axis=0)
    spread = np.abs(x).max(axis=0)
    const = np.flatnonzero(~(scale > 1e-12 * np.maximum(spread, np.finfo(np.float64).tiny)))
    if const.size:
        raise TrainingDataError(
            f"column {int(const[0])} of X is constant (value {x[0, const[0]]!r}); a Gaussian "
            "mixture over it is degenerate — drop the column"
        )
    return _Standardiser(offset=offset, scale=scale)


def _features(
    z: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.intp], NDArray[np.intp]]:
    """Sufficient-statistics features Φᵀ, rows [1, z_i, z_i z_j (i ≤ j)], shape (F, N)."""
    n, d = z.shape
    iu, ju = np.triu_indices(d)
    phi_t = np.empty((1 + d + iu.size, n))
    phi_t[0] = 1.0
    phi_t[1 : 1 + d] = z.T
    phi_t[1 + d :] = z.T[iu] * z.T[ju]
    return phi_t, iu, ju


def _weights(
    log_priors: NDArray[np.float64],
    means: NDArray[np.float64],
    covs: NDArray[np.float64],
    iu: NDArray[np.intp],
    ju: NDArray[np.intp],
    reg: float,
) -> NDArray[np.float64]:
    """Feature weights W (K, F) with W_k · Φ_n = log π_k + log N(z_n; μ_k, Σ_k) − ½ reg tr Λ_k.

    (z − μ)ᵀ Λ (z − μ) = zᵀΛz − 2 μᵀΛz + μᵀΛμ, Λ = Σ⁻¹, so the log density is linear in Φ_n.
    The last term is E_ε[log N(z + ε; μ, Σ)] − log N(z; μ, Σ) for jitter ε ~ N(0, reg I); with it
    the floored M-step Σ = S/N + reg I is the exact maximiser and EM is monotone (reg = 0 gives
    the plain log density).
    """
    k, d = means.shape
    chol = np.linalg.cholesky(covs)
    prec = np.linalg.inv(covs)  # Λ_k, (K, D, D)
    prec = 0.5 * (prec + np.swapaxes(prec, 1, 2))
    half_logdet = np.log(np.diagonal(chol, axis1=1, axis2=2)).sum(axis=1)  # ½ log|Σ_k|
    lam_mu = np.einsum("kij,kj->ki", prec, means)  # Λμ, (K, D)
    w = np.empty((k, 1 + d + iu.size))
    w[:, 0] = (
        log_priors
        - 0.5 * d * _LOG_2PI
        - half_logdet
        - 0.5 * np.einsum("ki,ki->k", means, lam_mu)
        - 0.5 * reg * np.trace(prec, axis1=1, axis2=2)
    )
    w[:, 1 : 1 + d] = lam_mu
    quad = -prec[:, iu, ju]  # −Λ_ij for i < j (the pair appears twice in zᵀΛz)
    quad[:, iu == ju] *= 0.5  # −½ Λ_ii on the diagonal
    w[:, 1 + d :] = quad
    return w


def _m_step(
    stats: NDArray[np.float64], d: int, iu: NDArray[np.intp], ju: NDArray[np.intp], reg: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Parameters from S = R Φ (K, F): columns N_k, Σ_n r z, Σ_n r z_i z_j."""
    eps = 10.0 * np.finfo(np.float64).eps
    nk = stats[:, 0] + eps  # N_k = Σ_n r_kn
    means = stats[:, 1 : 1 + d] / nk[:, None]  # μ_k = Σ_n r_kn z_n / N_k
    second = np.empty((stats.shape[0], d, d))
    second[:, iu, ju] = stats[:, 1 + d :] / nk[:, None]
    second[:, ju, iu] = second[:, iu, ju]  # E_k[z zᵀ]
    covs = second - means[:, :, None] * means[:, None, :]  # Σ_k = E_k[z zᵀ] − μ_k μ_kᵀ
    covs[:, np.arange(d), np.arange(d)] += reg  # floor: reg_rel × (unit variance in z-space)
    priors = nk / nk.sum()  # π_k = N_k / N
    return priors, means, covs


def _kmeans_init(z: NDArray[np.float64], k: int, rng: np.random.Generator) -> NDArray[np.float64]:
    """Hard responsibilities (K, N) from k-means++ and Lloyd iterations on a random subsample."""
    full_t = np.ascontiguousarray(z.T)  # (D, N)
    if z.shape[0] > _KMEANS_SAMPLE:
        z = z[rng.choice(z.shape[0], size=_KMEANS_SAMPLE, replace=False)]
    n, d = z.shape
    z_t = np.ascontiguousarray(z.T)  # (D, n)
    sq = np.einsum("dn,dn->n", z_t, z_t)  # ‖z_n‖²
    centers = np.empty((k, d))
    centers[0] = z[rng.integers(n)]
    closest = ((z - centers[0]) ** 2).sum(axis=1)
    n_trials = 2 + int(math.log(k)) if k > 1 else 1
    for c in range(1, k):
        total = closest.sum()
        if total <= 0.0:  # fewer distinct points than components
            cand = rng.integers(n, size=n_trials)
        else:
            cand = np.searchsorted(np.cumsum(closest), rng.random(n_trials) * total)
            cand = np.minimum(cand, n - 1)
        d2 = sq[cand][:, None] - 2.0 * z[cand] @ z_t + sq  # ‖c‖² − 2 c·z + ‖z‖², (trials, N)
        np.maximum(d2, 0.0, out=d2)
        pot = np.minimum(closest, d2).sum(axis=1)
        best = int(np.argmin(pot))
        centers[c] = z[cand[best]]
        closest = np.minimum(closest, d2[best])
    labels = np.zeros(n, dtype=np.intp)
    for it in range(_KMEANS_ITERS):
        d2 = (centers**2).sum(axis=1)[:, None] - 2.0 * centers @ z_t  # ‖c‖² − 2 c·z, (K, N)
        new = np.argmin(d2, axis=0)
        if it > 0 and np.array_equal(new, labels):
            break
        labels = new
        counts = np.bincount(labels, minlength=k)
        nonempty = counts > 0
        for dim in range(d):
            sums = np.bincount(labels, weights=z_t[dim], minlength=k)
            centers[nonempty, dim] = sums[nonempty] / counts[nonempty]
    d2 = (centers**2).sum(axis=1)[:, None] - 2.0 * centers @ full_t
    labels = np.argmin(d2, axis=0)  # nearest centre for every point, (N,)
    resp = np.zeros((k, full_t.shape[1]))
    resp[labels, np.arange(full_t.shape[1])] = 1.0
    return resp


_Params = tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]
_EMResult = tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], float, int, bool]


def _em_map(
    phi_t: NDArray[np.float64],
    d: int,
    iu: NDArray[np.intp],
    ju: NDArray[np.intp],
    reg: float,
    params: _Params,
) -> tuple[_Params, float]:
    """One EM step θ ↦ F(θ); also returns the objective ℓ(θ) (mean per point) at the input."""
    priors, means, covs = params
    log_w = _weights(np.log(priors), means, covs, iu, ju, reg) @ phi_t  # (K, N)
    lse, resp = normalise_log_weights(log_w)  # r_kn = π_k g_k(z_n) / Σ_j π_j g_j(z_n)
    return _m_step(resp @ phi_t.T, d, iu, ju, reg), float(lse.mean())  # ℓ = (1/N) Σ_n lse_n


def _pack(params: _Params) -> NDArray[np.float64]:
    """Unconstrained vector θ = [log π, μ, log diag L, strictly-lower L], Σ = L Lᵀ."""
    priors, means, covs = params
    d = means.shape[1]
    chol = np.linalg.cholesky(covs)
    il, jl = np.tril_indices(d, -1)
    return np.concatenate(
        [
            np.log(priors),
            means.ravel(),
            np.log(np.diagonal(chol, axis1=1, axis2=2)).ravel(),
            chol[:, il, jl].ravel(),
        ]
    )


def _unpack(theta: NDArray[np.float64], k: int, d: int) -> _Params | None:
    """Inverse of :func:`_pack`; ``None`` when θ maps to non-finite parameters."""
    with np.errstate(over="ignore", invalid="ignore"):
        log_p = theta[:k] - theta[:k].max()
        priors = np.exp(log_p)
        priors /= priors.sum()  # softmax
        o = k
        means = theta[o : o + k * d].reshape(k, d)
        o += k * d
        chol = np.zeros((k, d, d))
        diag = np.arange(d)
        chol[:, diag, diag] = np.exp(theta[o : o + k * d].reshape(k, d))
        o += k * d
        il, jl = np.tril_indices(d, -1)
        chol[:, il, jl] = theta[o:].reshape(k, il.size)
        covs = chol @ np.swapaxes(chol, 1, 2)  # Σ = L Lᵀ
    if not (np.all(np.isfinite(priors)) and np.all(np.isfinite(covs)) and priors.min() > 0.0):
        return None
    return priors, means.copy(), covs


def _em_squarem(
    phi_t: NDArray[np.float64],
    d: int,
    iu: NDArray[np.intp],
    ju: NDArray[np.intp],
    start: _Params,
    reg: float,
    tol_rel: float,
    max_iter: int,
) -> _EMResult:
    """EM from initial parameters, accelerated by SQUAREM, monotone in the objective.

    SQUAREM (Varadhan & Roland 2008, step length SqS3): from θ₀ take two EM steps θ₁, θ₂,
    r = θ₁ − θ₀, v = θ₂ − θ₁ − r, α = min(−‖r‖/‖v‖, −1), θ' = θ₀ − 2αr + α²v, then one EM step
    from θ'. θ' is kept only if ℓ(θ') ≥ ℓ(θ₁), else α is halved towards −1 (α = −1 is θ₂).
    The test is plain EM's: stop when one EM step gains |ℓ(θ₁) − ℓ(θ₀)| ≤ tol_rel·max(|ℓ|, 1).
    Every returned θ is an EM output, so the covariance floor holds. ``max_iter`` counts EM steps.
    """
    k = start[0].shape[0]
    p0 = start
    ll = -math.inf
    n_maps = 0
    converged = False
    while n_maps < max_iter:
        p1, l0 = _em_map(phi_t, d, iu, ju, reg, p0)
        p2, l1 = _em_map(phi_t, d, iu, ju, reg, p1)
        n_maps += 2
        ll = l1
        if abs(l1 - l0) <= tol_rel * max(abs(l1), 1.0):  # |Δℓ| ≤ tol_rel · max(|ℓ|, 1)
            p0, converged = p2, True
            break
        t0, t1, t2 = _pack(p0), _pack(p1), _pack(p2)
        r = t1 - t0
        v = t2 - t1 - r
        norm_v = math.sqrt(float(v @ v))
        alpha = -math.sqrt(float(r @ r)) / norm_v if norm_v > 0.0 else -1.0
        alpha = min(alpha, -1.0)
        nxt = p2
        while alpha < -1.0 and n_maps < max_iter:
            cand = _unpack(t0 - 2.0 * alpha * r + alpha * alpha * v, k, d)
            if cand is not None:
                try:
                    p3, l3 = _em_map(phi_t, d, iu, ju, reg, cand)
                except np.linalg.LinAlgError:
                    l3 = -math.inf
                n_maps += 1
                if math.isfinite(l3) and l3 >= l1:
                    nxt, ll = p3, l3
                    break
            alpha = (alpha - 1.0) / 2.0  # back-track towards the plain EM step
            if alpha > -1.01:
                alpha = -1.0
        p0 = nxt
    return p0[0], p0[1], p0[2], ll, n_maps, converged


def _fit_z(
    z: NDArray[np.float64],
    n_components: int,
    rng: np.random.Generator,
    restarts: int,
    reg_rel: float,
    tol_rel: float,
    max_iter: int,
) -> _ZFit:
    """Short runs from every restart, then the best one continued to ``tol_rel`` (em-EM)."""
    d = z.shape[1]
    phi_t, iu, ju = _features(z)
    screen_tol = max(tol_rel, _SCREEN_TOL_REL) if restarts > 1 else tol_rel
    runs: list[_EMResult] = []
    for r in range(restarts):
        resp = _kmeans_init(z, n_components, rng)
        start = _m_step(resp @ phi_t.T, d, iu, ju, reg_rel)
        runs.append(_em_squarem(phi_t, d, iu, ju, start, reg_rel, screen_tol, max_iter))
        logger.debug(
            "EM restart %d: objective %.6f (z-space) after %d steps, converged=%s",
            r,
            runs[-1][3],
            runs[-1][4],
            runs[-1][5],
        )
    true_ll = [_mean_log_likelihood_z(phi_t, iu, ju, run) for run in runs]
    best = runs[int(np.argmax(true_ll))]
    priors, means, covs, _, n_iter, converged = best
    if screen_tol > tol_rel and n_iter < max_iter:
        more = _em_squarem(
            phi_t, d, iu, ju, (priors, means, covs), reg_rel, tol_rel, max_iter - n_iter
        )
        priors, means, covs, _, extra, converged = more
        n_iter += extra
    if not converged:
        logger.warning(
            "EM did not converge in %d steps (K=%d, tol_rel=%g)", max_iter, n_components, tol_rel
        )
    final = _mean_log_likelihood_z(phi_t, iu, ju, (priors, means, covs))
    return _ZFit(priors, means, covs, final, n_iter, converged, tuple(true_ll))


def _mean_log_likelihood_z(
    phi_t: NDArray[np.float64],
    iu: NDArray[np.intp],
    ju: NDArray[np.intp],
    run: _EMResult | _Params,
) -> float:
    """Unpenalised mean log-likelihood (1/N) Σ_n log Σ_k π_k N(z_n; μ_k, Σ_k)."""
    priors, means, covs = run[0], run[1], run[2]
    lse, _ = normalise_log_weights(_weights(np.log(priors), means, covs, iu, ju, 0.0) @ phi_t)
    return float(lse.mean())


def _to_original(zfit: _ZFit, std: _Standardiser) -> tuple[NDArray[np.float64], ...]:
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
    _check_hyper(n_components, restarts, reg_rel, tol_rel, max_iter)
    x = _validate_data(X, n_components)
    std = _standardiser(x)
    z = (x - std.offset) / std.scale
    zfit = _fit_z(z, n_components, rng, restarts, reg_rel, tol_rel, max_iter)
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

    - **Standardised**: EM runs on z = (x − mean)/std per dimension, so the fit does not depend
      on the units; the result is mapped back (μ_x = mean + std ⊙ μ_z, Σ_x = S Σ_z S,
      S = diag(std)).
    - **Relative covariance floor**: every M-step sets Σ_z = S_k/N_k + ``reg_rel``·I, i.e. a
      floor of ``reg_rel`` × each dimension's variance in the original units. To keep EM
      monotone with the floor, the E-step weighs component k by
      π_k N(z; μ_k, Σ_k)·exp(−½ reg_rel tr Σ_k⁻¹), the expected likelihood of the data jittered
      by N(0, reg_rel·I); without that factor (as in scikit-learn's ``reg_covar``) the floored
      iteration has no objective and was measured to drift for hundreds of iterations.
    - **Restarts**: each is seeded by k-means++ and Lloyd iterations on a subsample (from
      ``rng``), run by EM to a screening tolerance max(``tol_rel``, 1e-4); the one with the
      highest log-likelihood is continued to ``tol_rel`` (em-EM, Biernacki et al. 2003).
    - **Convergence**: when one EM step changes the mean z-space objective per point ℓ by
      |Δℓ| ≤ ``tol_rel``·max(|ℓ|, 1) (the floor of 1 keeps the test meaningful when ℓ crosses
      zero). The iteration is accelerated by SQUAREM (Varadhan & Roland 2008) with a monotone
      safeguard; every returned parameter set is an EM output.
    - **Fast iterations**: with features Φ_n = [1, z_n, z_n,i z_n,j (i ≤ j)], log π_k N(z_n|k)
      is linear in Φ_n, so the E-step is one product W Φᵀ and the M-step one product R Φ,
      from which N_k, μ_k and Σ_k = E_k[z zᵀ] − μ_k μ_kᵀ follow; in z-space the cancellation
      in both is far below the covariance floor.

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


def n_free_parameters(n_components: int, n_dims: int) -> int:
    """Free parameters of a full-covariance GMM: (K − 1) + K·D + K·D(D + 1)/2."""
    k, d = n_components, n_dims
    return (k - 1) + k * d + k * d * (d + 1) // 2


def bic(mean_log_likelihood: float, n_points: int, n_components: int, n_dims: int) -> float:
    """Bayesian information criterion.

    Args:
        mean_log_likelihood: average log p(x_n) in nats per point.
        n_points: N.
        n_components: K.
        n_dims: D.

    Returns:
        BIC = −2 N ℓ̄ + p ln N with p from :func:`n_free_parameters` (lower is better).
    """
    p = n_free_parameters(n_components, n_dims)
    return -2.0 * n_points * mean_log_likelihood + p * math.log(n_points)


@dataclass(frozen=True)
class ComponentSelection:
    """Outcome of :func:`select_n_components`.

    Attributes:
        n_components: the chosen K.
        criterion: ``"bic"`` (scores are BIC values, lower is better) or ``"heldout"`` (scores are
            the mean held-out log-likelihood in nats per point of left-out demonstrations,
            higher is better).
        candidates: the K values tried, increasing.
        scores: one score per candidate.
    """

    n_components: int
    criterion: SelectionCriterion
    candidates: tuple[int, ...]
    scores: tuple[float, ...]


def select_n_components(
    demos: Sequence[ArrayLike],
    candidates: Sequence[int],
    rng: np.random.Generator,
    *,
    criterion: SelectionCriterion = "bic",
    restarts: int = 3,
    reg_rel: float = 1e-4,
    tol_rel: float = 1e-6,
    max_iter: int = 500,
) -> ComponentSelection:
    """Choose the number of components K by BIC or by leave-one-demonstration-out likelihood.

    ``"bic"`` fits every candidate on all demonstrations stacked and scores
    BIC = −2 ln L + p ln N. ``"heldout"`` fits, for each demonstration in turn, a model on the
    others and scores the log-likelihood of every point of the left-out demonstration; the score
    of K is the mean over all points of all folds, Σ_folds Σ_{n ∈ fold} log p(x_n) / N. Whole
    demonstrations are held out because points inside one are strongly correlated. Ties go to
    the smallest K.

    Args:
        demos: demonstrations, each shape (T_i, D) with the same D (at least 2 for
            ``"heldout"``).
        candidates: K values to try, each ≥ 1, non-empty.
        rng: random generator for the fits.
        criterion: ``"bic"`` or ``"heldout"``.
        restarts: as in :func:`fit_gmm`.
        reg_rel: as in :func:`fit_gmm`.
        tol_rel: as in :func:`fit_gmm`.
        max_iter: as in :func:`fit_gmm`.

    Returns:
        A :class:`ComponentSelection` with the chosen K and one score per candidate.

    Raises:
        ConfigError: no candidates, an unknown criterion or a bad hyper-parameter.
        TrainingDataError: demonstrations of different widths, or too few for the criterion.
    """
    cands = tuple(sorted({int(c) for c in candidates}))
    if not cands:
        raise ConfigError("candidates must not be empty")
    if criterion not in ("bic", "heldout"):
        raise ConfigError(f"unknown criterion {criterion!r}. Available: bic, heldout")
    arrays = [np.asarray(a, dtype=np.float64) for a in demos]
    if not arrays:
        raise TrainingDataError("no demonstrations given")
    widths = {a.shape[1] if a.ndim == 2 else -1 for a in arrays}
    if len(widths) != 1 or -1 in widths:
        raise TrainingDataError(
            f"every demonstration must have shape (T_i, D) with one D, got "
            f"{[a.shape for a in arrays]}"
        )
    scores: list[float] = []
    if criterion == "bic":
        x = np.concatenate(arrays)
        for k in cands:
            _check_hyper(k, restarts, reg_rel, tol_rel, max_iter)
            xv = _validate_data(x, k)
            std = _standardiser(xv)
            zfit = _fit_z(
                (xv - std.offset) / std.scale, k, rng, restarts, reg_rel, tol_rel, max_iter
            )
            scores.append(bic(zfit.mean_ll_z - std.log_jacobian, xv.shape[0], k, xv.shape[1]))
        best = int(np.argmin(scores))
    else:
        if len(arrays) < 2:
            raise TrainingDataError("held-out selection needs at least 2 demonstrations")
        total_points = sum(a.shape[0] for a in arrays)
        for k in cands:
            _check_hyper(k, restarts, reg_rel, tol_rel, max_iter)
            total = 0.0
            for i, held in enumerate(arrays):
                train = _validate_data(np.concatenate(arrays[:i] + arrays[i + 1 :]), k)
                std = _standardiser(train)
                zfit = _fit_z(
                    (train - std.offset) / std.scale, k, rng, restarts, reg_rel, tol_rel, max_iter
                )
                z_held = (held - std.offset) / std.scale
                log_w = component_log_densities(z_held, zfit.means, zfit.covariances)
                log_w += np.log(zfit.priors)[:, None]
                lse, _ = normalise_log_weights(log_w)
                total += float(lse.sum()) - held.shape[0] * std.log_jacobian
            scores.append(total / total_points)
        best = int(np.argmax(scores))
    return ComponentSelection(
        n_components=cands[best], criterion=criterion, candidates=cands, scores=tuple(scores)
    )
