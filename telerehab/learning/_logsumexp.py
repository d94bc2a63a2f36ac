"""Log-sum-exp over mixture components, shared by the EM fit and GMR."""

import numpy as np
from numpy.typing import NDArray

_MIN_LOG_WEIGHT = -700.0


def normalise_log_weights(
    log_w: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Normalise log-weights over the component axis in the log domain.

    The component axis is the first so that every reduction runs over contiguous rows of
    length N (about ten times faster than reducing a short trailing axis).

    Args:
        log_w: log-weights a_kn, shape (K, N); overwritten.

    Returns:
        ``(lse, weights)``: ``lse`` shape (N,) with lse_n = log Σ_k exp(a_kn);
        ``weights`` shape (K, N), h_kn = exp(a_kn − lse_n), stored in the memory of ``log_w``.
    """
    top = np.maximum.reduce(log_w, axis=0)  # m_n = max_k a_kn
    np.subtract(log_w, top, out=log_w)
    # Clamp at −700: exp(−700) ≈ 1e−304 changes every sum (≥ 1) by < K·1e−304 relative, and
    # numpy's exp is ~15× slower on arguments below −708 (the subnormal/underflow path).
    np.maximum(log_w, _MIN_LOG_WEIGHT, out=log_w)
    np.exp(log_w, out=log_w)  # e_kn = exp(a_kn − m_n) ∈ (0, 1], one of them is 1
    total = np.add.reduce(log_w, axis=0)  # s_n = Σ_k e_kn ≥ 1
    np.multiply(log_w, 1.0 / total, out=log_w)  # h_kn = e_kn / s_n
    return top + np.log(total), log_w
