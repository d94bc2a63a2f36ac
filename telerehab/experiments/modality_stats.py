"""Statistics of the modality experiment: effect sizes, intervals over seeds, position bins.

Numbers in, numbers out (numpy and scipy only); each formula is written beside its line.

- :func:`hedges_g`: the standardised difference of two samples with the small-sample
  correction.
- :func:`t_interval` and :func:`bootstrap_interval`: the 95 % interval of a mean over seeds.
- :func:`bin_edges`, :func:`between_within_variance`: the velocity's variance over
  demonstrations, separated on position bins into a between-trial part (how much the trials'
  mean velocity at a position differs) and a within-trial part (how much one trial's velocity
  scatters inside a bin: jitter, ripple, and the profile's change across the bin).
- :func:`imitation_velocity_rmse`: how far the imitation's velocity is from the
  demonstrations' mean velocity, on the same kind of position grid.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Final

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import special, stats

from telerehab.errors import ConfigError
from telerehab.validation import check_number

F64 = NDArray[np.float64]

DEFAULT_BINS: Final = 50
"""Position bins over the demonstrated range (5 mm each over a 250 mm drawer)."""
BOOTSTRAP_RESAMPLES: Final = 10_000
BOOTSTRAP_SEED: Final = 0


def _sample(values: ArrayLike, name: str, minimum: int) -> F64:
    a = np.asarray(values, dtype=np.float64).ravel()
    if a.size < minimum or not np.all(np.isfinite(a)):
        raise ConfigError(f"{name}: needs at least {minimum} finite values, got {a.tolist()}")
    return a


def hedges_g(control: ArrayLike, treatment: ArrayLike) -> float:
    """Hedges' g of ``treatment`` against ``control`` (positive: treatment larger).

    Args:
        control: the first sample (here RMKT), at least 2 values.
        treatment: the second sample (here TMKT), at least 2 values.

    Returns:
        g; NaN when both samples have no spread.

    Raises:
        ConfigError: fewer than 2 finite values in a sample.
    """
    a = _sample(control, "control", 2)
    b = _sample(treatment, "treatment", 2)
    n1, n2 = a.size, b.size
    df = n1 + n2 - 2
    # pooled SD: s_p = sqrt(((n1-1) s1² + (n2-1) s2²) / (n1 + n2 - 2)), s² with ddof = 1
    s_p = math.sqrt(((n1 - 1) * a.var(ddof=1) + (n2 - 1) * b.var(ddof=1)) / df)
    if s_p == 0.0:
        return math.nan
    d = (b.mean() - a.mean()) / s_p  # Cohen's d
    # exact small-sample correction J(df) = Γ(df/2) / (sqrt(df/2) Γ((df-1)/2))
    # (≈ 1 - 3 / (4 df - 1)); g = J d
    j = math.exp(special.gammaln(df / 2) - special.gammaln((df - 1) / 2)) / math.sqrt(df / 2)
    return float(j * d)


def t_interval(values: ArrayLike, confidence: float = 0.95) -> tuple[float, float]:
    """The Student t-interval of the mean: x̄ ± t_{(1+c)/2, n-1} · s / √n.

    Args:
        values: the sample (e.g. one ratio per seed), at least 2 values.
        confidence: the coverage, in (0, 1).

    Returns:
        (low, high).

    Raises:
        ConfigError: fewer than 2 finite values, or a confidence outside (0, 1).
    """
    check_number("confidence", confidence, gt=0.0, lt=1.0)
    x = _sample(values, "values", 2)
    n = x.size
    half = stats.t.ppf((1.0 + confidence) / 2.0, n - 1) * x.std(ddof=1) / math.sqrt(n)
    return float(x.mean() - half), float(x.mean() + half)


def bootstrap_interval(
    values: ArrayLike,
    confidence: float = 0.95,
    *,
    resamples: int = BOOTSTRAP_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
) -> tuple[float, float]:
    """The percentile bootstrap interval of the mean, seeded (the same input, the same bounds).

    Args:
        values: the sample, at least 2 values.
        confidence: the coverage, in (0, 1).
        resamples: bootstrap resamples (each of n values drawn with replacement).
        seed: the generator's seed (``numpy.random.default_rng``).

    Returns:
        (low, high): the (1-c)/2 and (1+c)/2 quantiles of the resampled means.

    Raises:
        ConfigError: fewer than 2 finite values, or arguments out of range.
    """
    check_number("confidence", confidence, gt=0.0, lt=1.0)
    check_number("resamples", resamples, ge=100, integer=True)
    x = _sample(values, "values", 2)
    rng = np.random.default_rng(seed)
    means = x[rng.integers(0, x.size, size=(resamples, x.size))].mean(axis=1)
    lo, hi = np.quantile(means, [(1.0 - confidence) / 2.0, (1.0 + confidence) / 2.0])
    return float(lo), float(hi)


def share_below(p_values: Sequence[float | None], alpha: float = 0.05) -> float | None:
    """The share of p-values below ``alpha`` (None when there is none to count)."""
    finite = [p for p in p_values if p is not None and math.isfinite(p)]
    if not finite:
        return None
    return sum(p < alpha for p in finite) / len(finite)


def bin_edges(positions: Sequence[ArrayLike], bins: int = DEFAULT_BINS) -> F64:
    """``bins`` equal position bins over the range every trial covers.

    The range is [max of the trials' minima, min of their maxima], so each bin lies inside
    every trial's travel.

    Raises:
        ConfigError: no trial, fewer than 1 bin, or trials with no common range.
    """
    check_number("bins", bins, ge=1, integer=True)
    if not positions:
        raise ConfigError("positions: needs at least one trial")
    lo = max(float(np.min(x)) for x in positions)
    hi = min(float(np.max(x)) for x in positions)
    if not hi > lo:
        raise ConfigError(f"the trials share no position range ([{lo}, {hi}])")
    return np.linspace(lo, hi, bins + 1)


def _binned(x: ArrayLike, v: ArrayLike, edges: F64) -> tuple[F64, F64, F64]:
    """Per bin: the count, the mean and the variance (ddof = 0) of ``v``'s samples."""
    xa = np.asarray(x, dtype=np.float64)
    va = np.asarray(v, dtype=np.float64)
    nb = edges.size - 1
    idx = np.searchsorted(edges, xa, side="right") - 1
    idx[xa == edges[-1]] = nb - 1  # the last edge belongs to the last bin
    keep = (idx >= 0) & (idx < nb)
    idx, va = idx[keep], va[keep]
    n = np.bincount(idx, minlength=nb).astype(np.float64)
    s1 = np.bincount(idx, weights=va, minlength=nb)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = s1 / n  # m_b = Σ v / n_b
        # var_b = Σ (v - m_b)² / n_b (two-pass: no cancellation)
        var = np.bincount(idx, weights=(va - mean[idx]) ** 2, minlength=nb) / n
    return n, mean, var


def between_within_variance(
    positions: Sequence[ArrayLike], velocities: Sequence[ArrayLike], edges: F64
) -> tuple[float, float]:
    """The velocity's variance over trials, separated on position bins.

    With m_kb and w_kb the mean and variance (ddof = 0) of trial k's velocity samples in bin b,
    and only the bins where every trial has at least 2 samples:

    - between-trial = mean over bins of var_k(m_kb) (ddof = 1): how the trials differ;
    - within-trial = mean over bins and trials of w_kb: how each trial scatters in a bin.

    Args:
        positions: per trial, the positions, shape (T_k,).
        velocities: per trial, the velocities, shape (T_k,).
        edges: the bin edges (:func:`bin_edges`).

    Returns:
        (between, within) in the velocity's unit squared; between is NaN with one trial, both
        NaN when no bin qualifies.

    Raises:
        ConfigError: mismatched trial counts.
    """
    if len(positions) != len(velocities) or not positions:
        raise ConfigError(f"{len(positions)} position and {len(velocities)} velocity trials")
    per = [_binned(x, v, edges) for x, v in zip(positions, velocities, strict=True)]
    counts = np.array([n for n, _, _ in per])
    means = np.array([m for _, m, _ in per])
    variances = np.array([w for _, _, w in per])
    ok = np.all(counts >= 2, axis=0)
    if not ok.any():
        return math.nan, math.nan
    within = float(variances[:, ok].mean())  # mean_{k,b} w_kb
    if len(per) < 2:
        return math.nan, within
    between = float(means[:, ok].var(axis=0, ddof=1).mean())  # mean_b var_k(m_kb)
    return between, within


def imitation_velocity_rmse(
    demo_positions: Sequence[ArrayLike],
    demo_velocities: Sequence[ArrayLike],
    position: ArrayLike,
    velocity: ArrayLike,
    edges: F64,
) -> float:
    """RMSE of the imitation's velocity against the demonstrations' mean, on position bins.

    In each bin b: the demonstrations' mean velocity d̄_b = mean_k m_kb (each trial's bin mean
    weighted alike) and the imitation's bin mean i_b; RMSE = sqrt(mean_b (i_b - d̄_b)²) over
    the bins where every demonstration and the imitation have a sample.

    Returns:
        The RMSE in the velocity's unit; NaN when no bin qualifies.

    Raises:
        ConfigError: mismatched trial counts or no demonstration.
    """
    if len(demo_positions) != len(demo_velocities) or not demo_positions:
        raise ConfigError(
            f"{len(demo_positions)} position and {len(demo_velocities)} velocity trials"
        )
    per = [_binned(x, v, edges) for x, v in zip(demo_positions, demo_velocities, strict=True)]
    counts = np.array([n for n, _, _ in per])
    demo_mean = np.array([m for _, m, _ in per])
    n_i, imit_mean, _ = _binned(position, velocity, edges)
    ok = np.all(counts >= 1, axis=0) & (n_i >= 1)
    if not ok.any():
        return math.nan
    diff = imit_mean[ok] - demo_mean[:, ok].mean(axis=0)  # i_b - d̄_b
    return float(np.sqrt(np.mean(diff**2)))
