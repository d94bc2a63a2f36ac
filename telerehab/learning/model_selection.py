"""Choose the number of mixture components: BIC or leave-one-demonstration-out likelihood."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from telerehab.errors import ConfigError
from telerehab.learning._logsumexp import normalise_log_weights
from telerehab.learning.em import check_hyper, fit_z, standardiser, validate_data
from telerehab.learning.errors import TrainingDataError
from telerehab.learning.gaussian_mixture import component_log_densities

SelectionCriterion = Literal["bic", "heldout"]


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
            check_hyper(k, restarts, reg_rel, tol_rel, max_iter)
            xv = validate_data(x, k)
            std = standardiser(xv)
            zfit = fit_z(
                (xv - std.offset) / std.scale, k, rng, restarts, reg_rel, tol_rel, max_iter
            )
            scores.append(bic(zfit.mean_ll_z - std.log_jacobian, xv.shape[0], k, xv.shape[1]))
        best = int(np.argmin(scores))
    else:
        if len(arrays) < 2:
            raise TrainingDataError("held-out selection needs at least 2 demonstrations")
        total_points = sum(a.shape[0] for a in arrays)
        for k in cands:
            check_hyper(k, restarts, reg_rel, tol_rel, max_iter)
            total = 0.0
            for i, held in enumerate(arrays):
                train = validate_data(np.concatenate(arrays[:i] + arrays[i + 1 :]), k)
                std = standardiser(train)
                zfit = fit_z(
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
