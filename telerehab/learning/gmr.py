"""Gaussian mixture regression: conditional mean and covariance of output dims given input dims."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from telerehab.errors import ConfigError
from telerehab.learning._logsumexp import normalise_log_weights
from telerehab.learning.errors import QueryError
from telerehab.learning.gaussian_mixture import GaussianMixtureModel

_LOG_2PI = math.log(2.0 * math.pi)
_CHUNK = 16384  # queries per vectorised block: bounds temporaries to K × 16384 × D doubles


def _readonly(a: NDArray[np.float64]) -> NDArray[np.float64]:
    a = np.ascontiguousarray(a, dtype=np.float64)
    a.setflags(write=False)
    return a


class GMR:
    """Gaussian mixture regression p(ξ_o | ξ_i) from a :class:`GaussianMixtureModel`.

    For component k with blocks μ_k = (μ_i, μ_o), Σ_k = [[Σ_ii, Σ_io], [Σ_oi, Σ_oo]]:

    - responsibility h_k(x) = π_k N(x; μ_i, Σ_ii) / Σ_j π_j N(x; μ_i,j, Σ_ii,j), computed in the
      log domain (log-sum-exp), so far-away queries never divide 0 by 0;
    - conditional mean m_k(x) = μ_o + A_k (x − μ_i), with A_k = Σ_oi Σ_ii⁻¹;
    - conditional covariance Σ'_k = Σ_oo − Σ_oi Σ_ii⁻¹ Σ_io (independent of x);
    - mixture mean m(x) = Σ_k h_k m_k and, by the law of total covariance,
      Σ(x) = Σ_k h_k (Σ'_k + m_k m_kᵀ) − m mᵀ = Σ_k h_k (Σ'_k + (m_k − m)(m_k − m)ᵀ);
      the centred second form is the one evaluated (no cancellation).

    This is the full conditional covariance of the mixture (why not seed 000's eq. (4):
    ``docs/learning.md``).

    All per-component constants are computed once here. The object is immutable.

    Args:
        model: the joint mixture.
        input_dims: indices of the input dimensions ξ_i (Di ≥ 1).
        output_dims: indices of the output dimensions ξ_o (Do ≥ 1), disjoint from the inputs.

    Raises:
        ConfigError: an index is out of range, repeated, or shared by inputs and outputs.
    """

    def __init__(
        self, model: GaussianMixtureModel, input_dims: Sequence[int], output_dims: Sequence[int]
    ) -> None:
        d = model.n_dims
        i_idx = tuple(int(i) for i in input_dims)
        o_idx = tuple(int(o) for o in output_dims)
        for name, idx in (("input_dims", i_idx), ("output_dims", o_idx)):
            if not idx:
                raise ConfigError(f"{name} must not be empty")
            if len(set(idx)) != len(idx) or any(not 0 <= i < d for i in idx):
                raise ConfigError(
                    f"{name} must be distinct indices in [0, {d}), got {idx}; "
                    f"dimensions are {', '.join(f'{j}={n}' for j, n in enumerate(model.dim_names))}"
                )
        if set(i_idx) & set(o_idx):
            raise ConfigError(f"input_dims {i_idx} and output_dims {o_idx} overlap")
        self._model = model
        self._input_dims = i_idx
        self._output_dims = o_idx

        ii = np.ix_(range(model.n_components), i_idx, i_idx)
        oi = np.ix_(range(model.n_components), o_idx, i_idx)
        oo = np.ix_(range(model.n_components), o_idx, o_idx)
        cov_ii = model.covariances[ii]  # Σ_ii, (K, Di, Di)
        cov_oi = model.covariances[oi]  # Σ_oi, (K, Do, Di)
        cov_oo = model.covariances[oo]  # Σ_oo, (K, Do, Do)
        chol = np.linalg.cholesky(cov_ii)  # Σ_ii = L Lᵀ
        chol_inv = np.linalg.inv(chol)  # L⁻¹, lower triangular
        inv_ii = np.swapaxes(chol_inv, 1, 2) @ chol_inv  # Σ_ii⁻¹ = L⁻ᵀ L⁻¹
        inv_ii = 0.5 * (inv_ii + np.swapaxes(inv_ii, 1, 2))
        reg = cov_oi @ inv_ii  # A_k = Σ_oi Σ_ii⁻¹, (K, Do, Di)
        cond = cov_oo - reg @ np.swapaxes(cov_oi, 1, 2)  # Σ'_k = Σ_oo − A_k Σ_io
        cond = 0.5 * (cond + np.swapaxes(cond, 1, 2))
        half_logdet = np.log(np.diagonal(chol, axis1=1, axis2=2)).sum(axis=1)  # ½ log|Σ_ii|
        n_in = len(i_idx)
        # log π_k N(x; μ_i, Σ_ii) = log_norm_k − ½ ‖L⁻¹ (x − μ_i)‖²
        log_norm = np.log(model.priors) - half_logdet - 0.5 * n_in * _LOG_2PI

        self._mu_i = _readonly(model.means[:, i_idx])  # (K, Di)
        self._mu_o = _readonly(model.means[:, o_idx])  # (K, Do)
        self._chol_inv_t = _readonly(np.swapaxes(chol_inv, 1, 2))  # L⁻ᵀ, (K, Di, Di)
        self._inv_ii = _readonly(inv_ii)
        self._half_logdet = _readonly(half_logdet)
        self._log_norm = _readonly(log_norm)
        self._reg = _readonly(reg)
        self._reg_t = _readonly(np.swapaxes(reg, 1, 2))  # Aᵀ, (K, Di, Do)
        self._cond = _readonly(cond)
        self._cond_flat = _readonly(cond.reshape(model.n_components, -1))  # (K, Do²)

        # Scalar fast path (Di = Do = 1): per component (μ_i, −½/σ_ii², log_norm, μ_o − r, A)
        # with r the prior-weighted output mean; predict_one accumulates deviations from r.
        self._scalar = n_in == 1 and len(o_idx) == 1
        shift = float(model.priors @ self._mu_o[:, 0]) if self._scalar else 0.0
        self._shift = shift
        self._terms: tuple[tuple[float, float, float, float, float], ...] = ()
        self._cond_vars: tuple[float, ...] = ()
        if self._scalar:
            self._cond_vars = tuple(float(c) for c in cond[:, 0, 0])
            self._terms = tuple(
                (
                    float(self._mu_i[k, 0]),
                    float(-0.5 * inv_ii[k, 0, 0]),
                    float(log_norm[k]),
                    float(self._mu_o[k, 0] - shift),
                    float(reg[k, 0, 0]),
                )
                for k in range(model.n_components)
            )

    @classmethod
    def from_names(
        cls, model: GaussianMixtureModel, inputs: Sequence[str], outputs: Sequence[str]
    ) -> GMR:
        """Build from dimension names, e.g. ``GMR.from_names(m, ["position"], ["velocity"])``.

        Raises:
            ConfigError: an unknown name (the message lists the available ones) or overlap.
        """
        return cls(
            model, [model.dim_index(n) for n in inputs], [model.dim_index(n) for n in outputs]
        )

    @property
    def model(self) -> GaussianMixtureModel:
        """The joint mixture this regression conditions."""
        return self._model

    @property
    def input_dims(self) -> tuple[int, ...]:
        """Indices of the input dimensions, length Di."""
        return self._input_dims

    @property
    def output_dims(self) -> tuple[int, ...]:
        """Indices of the output dimensions, length Do."""
        return self._output_dims

    @property
    def regression_matrices(self) -> NDArray[np.float64]:
        """A_k = Σ_oi Σ_ii⁻¹, shape (K, Do, Di), read-only."""
        return self._reg

    @property
    def conditional_covariances(self) -> NDArray[np.float64]:
        """Σ'_k = Σ_oo − Σ_oi Σ_ii⁻¹ Σ_io, shape (K, Do, Do), read-only."""
        return self._cond

    @property
    def input_precisions(self) -> NDArray[np.float64]:
        """Σ_ii⁻¹, shape (K, Di, Di), read-only."""
        return self._inv_ii

    def _check(self, Xq: ArrayLike) -> NDArray[np.float64]:
        x = np.asarray(Xq, dtype=np.float64)
        di = len(self._input_dims)
        if x.ndim != 2 or x.shape[1] != di:
            raise QueryError(f"queries must have shape (M, {di}), got {x.shape}")
        if not np.all(np.isfinite(x)):
            bad = int(np.argwhere(~np.isfinite(x))[0][0])
            raise QueryError(f"query row {bad} is not finite: {x[bad].tolist()}")
        return x

    def _log_weights(self, x: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
        """Log-weights log π_k N(x_m; μ_i, Σ_ii), (K, M), and deviations x − μ_i, (K, M, Di)."""
        diff = x[None, :, :] - self._mu_i[:, None, :]  # x − μ_i, (K, M, Di)
        y = diff @ self._chol_inv_t  # (L⁻¹ (x − μ_i))ᵀ, (K, M, Di)
        log_w = self._log_norm[:, None] - 0.5 * np.einsum("kmi,kmi->km", y, y)
        return log_w, diff

    def predict(self, Xq: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Conditional mean and covariance for a batch of queries, in one call.

        Args:
            Xq: queries, shape (M, Di), in the units of the input dimensions.

        Returns:
            ``(mean, cov)``: ``mean`` shape (M, Do) in the output units; ``cov`` shape
            (M, Do, Do), entry (a, b) in units[a]·units[b] of the outputs.

        Raises:
            QueryError: wrong shape or non-finite queries.
        """
        x = self._check(Xq)
        m_total = x.shape[0]
        n_out = len(self._output_dims)
        mean = np.empty((m_total, n_out))
        cov = np.empty((m_total, n_out, n_out))
        if self._scalar:
            self._predict_scalar(x[:, 0], mean[:, 0], cov[:, 0, 0])
            return mean, cov
        for lo in range(0, m_total, _CHUNK):
            hi = min(lo + _CHUNK, m_total)
            log_w, diff = self._log_weights(x[lo:hi])
            _, h = normalise_log_weights(log_w)  # h_k(x), (K, M)
            cmean = self._mu_o[:, None, :] + diff @ self._reg_t  # m_k = μ_o + A_k (x − μ_i)
            mu = np.einsum("km,kmo->mo", h, cmean)  # m = Σ_k h_k m_k, (M, Do)
            dev = cmean - mu[None, :, :]  # m_k − m, (K, M, Do)
            if n_out == 1:
                # Σ = Σ_k h_k (σ'_k² + (m_k − m)²)
                var = h.T @ self._cond_flat[:, 0] + np.einsum("km,km->m", h, dev[:, :, 0] ** 2)
                cov[lo:hi, 0, 0] = var
            else:
                # Σ = Σ_k h_k Σ'_k + Σ_k h_k (m_k − m)(m_k − m)ᵀ
                within = (h.T @ self._cond_flat).reshape(hi - lo, n_out, n_out)
                between = np.einsum("km,kma,kmb->mab", h, dev, dev)
                cov[lo:hi] = within + between
            mean[lo:hi] = mu
        return mean, cov

    def _predict_scalar(
        self, x: NDArray[np.float64], mean: NDArray[np.float64], var: NDArray[np.float64]
    ) -> None:
        """Di = Do = 1 batch, same formulas as the general path with (K, M) arrays only."""
        mu_i = self._mu_i[:, 0:1]  # (K, 1)
        half_prec = 0.5 * self._inv_ii[:, 0, 0:1]
        mu_o = self._mu_o[:, 0:1]
        slope = self._reg[:, 0, 0:1]
        cond = self._cond_flat[:, 0]
        log_norm = self._log_norm[:, None]
        for lo in range(0, x.shape[0], _CHUNK):
            hi = min(lo + _CHUNK, x.shape[0])
            diff = x[None, lo:hi] - mu_i  # x − μ_i, (K, M)
            log_w = log_norm - half_prec * diff * diff  # log π_k N(x; μ_i, σ_ii²)
            _, h = normalise_log_weights(log_w)
            cmean = mu_o + slope * diff  # m_k = μ_o + A_k (x − μ_i)
            mu = np.einsum("km,km->m", h, cmean)  # m = Σ_k h_k m_k
            cmean -= mu  # m_k − m
            cmean *= cmean
            cmean += cond[:, None]  # σ'_k² + (m_k − m)²
            var[lo:hi] = np.einsum("km,km->m", h, cmean)  # σ² = Σ_k h_k (σ'_k² + (m_k − m)²)
            mean[lo:hi] = mu

    def log_marginal(self, Xq: ArrayLike) -> NDArray[np.float64]:
        """Marginal log-likelihood of each query under the input marginal of the mixture.

        A low value flags a query outside the demonstrated region (out of distribution).

        Args:
            Xq: queries, shape (M, Di).

        Returns:
            log p(x_m) = log Σ_k π_k N(x_m; μ_i,k, Σ_ii,k), shape (M,), in nats (density in the
            inverse product of the input units).

        Raises:
            QueryError: wrong shape or non-finite queries.
        """
        x = self._check(Xq)
        out = np.empty(x.shape[0])
        for lo in range(0, x.shape[0], _CHUNK):
            hi = min(lo + _CHUNK, x.shape[0])
            log_w, _ = self._log_weights(x[lo:hi])
            out[lo:hi], _ = normalise_log_weights(log_w)
        return out

    def predict_one(self, x: float) -> tuple[float, float]:
        """Fast path for one scalar query per control tick (Di = Do = 1), plain floats.

        Same formulas as :meth:`predict`: log-domain responsibilities
        a_k = log_norm_k − ½ (x − μ_i,k)²/σ²_ii,k, e_k = exp(a_k − max_j a_j),
        m = r + Σ e_k d_k / Σ e_k with d_k = m_k − r, and
        σ² = Σ e_k (σ'_k² + d_k²) / Σ e_k − (m − r)², with r = Σ_k π_k μ_o,k, so the
        subtraction only cancels at the scale of the output spread, not of its offset.
        No allocation besides the two lists of K floats.

        Args:
            x: the input value, in the input unit.

        Returns:
            ``(mean, variance)`` in the output unit and its square.

        Raises:
            ConfigError: the regression is not 1-D in and 1-D out (use :meth:`predict`).
            QueryError: ``x`` is not finite.
        """
        if not self._scalar:
            raise ConfigError(
                f"predict_one needs one input and one output dimension, this GMR has inputs "
                f"{self._input_dims} and outputs {self._output_dims}; use predict()"
            )
        if not math.isfinite(x):
            raise QueryError(f"query {x!r} is not finite")
        exp = math.exp
        logs = []
        devs = []
        top = -math.inf
        for mu_i, neg_half_prec, log_norm, dev_o, slope in self._terms:
            dx = x - mu_i
            a = log_norm + neg_half_prec * dx * dx  # log π_k N(x; μ_i, σ_ii²)
            logs.append(a)
            devs.append(dev_o + slope * dx)  # d_k = m_k − r
            if a > top:
                top = a
        s0 = s1 = s2 = 0.0
        for a, dev, var_k in zip(logs, devs, self._cond_vars, strict=True):
            e = exp(a - top)
            s0 += e
            s1 += e * dev
            s2 += e * (var_k + dev * dev)  # σ'_k² + d_k²
        d_mean = s1 / s0
        return self._shift + d_mean, s2 / s0 - d_mean * d_mean
