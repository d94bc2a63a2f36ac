"""Expectation-maximisation of a Gaussian mixture in standardised space (the engine of the fit).

Holds the input checks, the standardiser, k-means++ seeding, the E/M steps on sufficient-
statistics features, SQUAREM acceleration and the restart screening; :mod:`gmm_fit` maps the
result back to the data's units. The algorithm is described in ``docs/learning.md``.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from telerehab.errors import ConfigError
from telerehab.learning._logsumexp import normalise_log_weights
from telerehab.learning.errors import TrainingDataError
from telerehab.learning.gaussian_mixture import LOG_2PI

logger = logging.getLogger(__name__)

_KMEANS_ITERS = 20
_KMEANS_SAMPLE = 8192  # k-means seeding and Lloyd iterations run on at most this many points
_SCREEN_TOL_REL = 1e-4  # restarts are compared after EM to this tolerance, the best continues


@dataclass(frozen=True)
class ZFit:
    """One fit in z-space: parameters, mean log-likelihood (nats per point), EM steps, restarts."""

    priors: NDArray[np.float64]
    means: NDArray[np.float64]  # z-space
    covariances: NDArray[np.float64]  # z-space
    mean_ll_z: float
    n_iter: int
    converged: bool
    restart_ll_z: tuple[float, ...]


@dataclass(frozen=True)
class Standardiser:
    """z = (x − offset) / scale per dimension; log p_x(x) = log p_z(z) − Σ_d log scale_d."""

    offset: NDArray[np.float64]  # (D,)
    scale: NDArray[np.float64]  # (D,)

    @property
    def log_jacobian(self) -> float:
        """Σ_d log scale_d, subtracted from a z-space log density to give the x-space one."""
        return float(np.log(self.scale).sum())


def validate_data(X: ArrayLike, n_components: int) -> NDArray[np.float64]:
    """``X`` as float64 (N, D) after checking it can carry ``n_components`` components.

    Raises:
        TrainingDataError: not numeric, not (N, D), non-finite, or N < max(2, n_components).
    """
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


def check_hyper(
    n_components: int, restarts: int, reg_rel: float, tol_rel: float, max_iter: int
) -> None:
    """Check the fit's hyper-parameters (ranges as in :func:`~telerehab.learning.gmm_fit.fit_gmm`).

    Raises:
        ConfigError: naming the first out-of-range value.
    """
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


def standardiser(x: NDArray[np.float64]) -> Standardiser:
    """Per-column mean and standard deviation of ``x`` (N, D), so the fit is unit-free.

    Raises:
        TrainingDataError: a column is constant (a mixture over it is degenerate).
    """
    offset = x.mean(axis=0)
    scale = x.std(axis=0)
    spread = np.abs(x).max(axis=0)
    const = np.flatnonzero(~(scale > 1e-12 * np.maximum(spread, np.finfo(np.float64).tiny)))
    if const.size:
        raise TrainingDataError(
            f"column {int(const[0])} of X is constant (value {x[0, const[0]]!r}); a Gaussian "
            "mixture over it is degenerate — drop the column"
        )
    return Standardiser(offset=offset, scale=scale)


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
        - 0.5 * d * LOG_2PI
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

    Stops when one EM step gains |ℓ(θ₁) − ℓ(θ₀)| ≤ tol_rel·max(|ℓ|, 1) or after ``max_iter`` EM
    steps. Every returned θ is an EM output, so the covariance floor holds. The step rule
    (SqS3 with back-tracking): ``docs/learning.md``.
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


def fit_z(
    z: NDArray[np.float64],
    n_components: int,
    rng: np.random.Generator,
    restarts: int,
    reg_rel: float,
    tol_rel: float,
    max_iter: int,
) -> ZFit:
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
    return ZFit(priors, means, covs, final, n_iter, converged, tuple(true_ll))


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
