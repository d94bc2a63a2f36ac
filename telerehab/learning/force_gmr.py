"""Baseline for seed 002: the therapist's force as a difference of two GMRs of force on position.

Not shaped like eq. 4–6 (no lever arm x_f − x, no per-component stiffness): one GMM over
(position, wrist force) of the assisted demonstrations, one of the unassisted ones, and

    f_T(x) = E[F | x, assisted] − E[F | x, unassisted],

bounded by the slave's force limit to [−limit, limit]. One axis (P = 1) only.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Final

import numpy as np
from numpy.typing import NDArray

from telerehab.errors import ModelFileError
from telerehab.learning.errors import TrainingDataError
from telerehab.learning.gaussian_mixture import GaussianMixtureModel
from telerehab.learning.gmm_fit import fit_gmm
from telerehab.learning.gmr import GMR
from telerehab.learning.model_io import load_gmm, save_gmm
from telerehab.learning.stiffness import ForceDemo

F64 = NDArray[np.float64]
GMR_KIND: Final = "telerehab.force_gmr"
_DIMS: Final = ("position", "force")


@dataclass(frozen=True, eq=False)
class ForceGmrModel:
    """f_T(x) = GMR_assisted(x) − GMR_unassisted(x), bounded to ±``max_force_n``.

    Attributes:
        assisted: GMM over (position [m], wrist force [N]) of the assisted demonstrations.
        unassisted: the same over the unassisted ones.
        goal_m: x_f, the mean assisted end point, shape (1,) [m] (reported, not used).
        max_force_n: bound of the reproduced force [N].
    """

    assisted: GaussianMixtureModel
    unassisted: GaussianMixtureModel
    goal_m: F64
    max_force_n: float

    def _gmrs(self) -> tuple[GMR, GMR]:
        cached = self.__dict__.get("_gmr")
        if cached is None:
            cached = (GMR(self.assisted, [0], [1]), GMR(self.unassisted, [0], [1]))
            object.__setattr__(self, "_gmr", cached)
        return cached

    def force_one(self, x_m: float) -> float:
        """f_T at one position [m] → [N] (the control tick's fast path)."""
        a, n = self._gmrs()
        f = a.predict_one(x_m)[0] - n.predict_one(x_m)[0]
        return min(max(f, -self.max_force_n), self.max_force_n)

    def force_n(self, x_m: F64) -> F64:
        """f_T for positions shape (M, 1) [m] → (M, 1) [N]."""
        a, n = self._gmrs()
        x = np.atleast_2d(np.asarray(x_m, dtype=np.float64))
        f = a.predict(x)[0] - n.predict(x)[0]
        out: F64 = np.clip(f, -self.max_force_n, self.max_force_n)
        return out


def fit_force_gmr(
    assisted: Sequence[ForceDemo],
    unassisted: Sequence[ForceDemo],
    n_components: int,
    max_force_n: float,
    *,
    seed: int = 0,
    restarts: int = 3,
) -> ForceGmrModel:
    """Fit the two GMMs over (position, force), each with ``n_components`` components.

    Raises:
        TrainingDataError: no demonstrations of either kind, or not one axis.
    """
    if not assisted or not unassisted:
        raise TrainingDataError("need assisted and unassisted demonstrations")
    if any(
        d.position_m.shape[1:] != (1,) or d.force_n.shape[1:] != (1,)
        for d in (*assisted, *unassisted)
    ):
        raise TrainingDataError("the force GMR baseline takes one axis (P = 1)")

    def fit(demos: Sequence[ForceDemo], stream: int) -> GaussianMixtureModel:
        data = np.concatenate([np.hstack([d.position_m, d.force_n]) for d in demos])
        return fit_gmm(
            data,
            n_components,
            np.random.default_rng([seed, stream]),
            restarts=restarts,
            dim_names=_DIMS,
            units=("m", "N"),
        )

    goal = np.mean([d.final_m for d in assisted], axis=0)
    return ForceGmrModel(fit(assisted, 3), fit(unassisted, 4), goal, float(max_force_n))


def save_force_gmr(folder: str | os.PathLike[str], model: ForceGmrModel) -> tuple[Path, Path]:
    """Write ``force_gmr_assisted.npz`` and ``force_gmr_unassisted.npz`` into ``folder``."""
    meta = {"kind": GMR_KIND, "goal_m": model.goal_m.tolist(), "max_force_n": model.max_force_n}
    base = Path(folder)
    return (
        save_gmm(base / "force_gmr_assisted.npz", model.assisted, {**meta, "part": "assisted"}),
        save_gmm(
            base / "force_gmr_unassisted.npz", model.unassisted, {**meta, "part": "unassisted"}
        ),
    )


def load_force_gmr(folder: str | os.PathLike[str]) -> ForceGmrModel:
    """Read the pair written by :func:`save_force_gmr`.

    Raises:
        ModelFileError: a file is invalid (see ``load_gmm``) or not part of a force GMR.
    """
    base = Path(folder)
    parts = []
    for part in ("assisted", "unassisted"):
        path = base / f"force_gmr_{part}.npz"
        gmm, meta = load_gmm(path)
        if meta.get("kind") != GMR_KIND or meta.get("part") != part or gmm.dim_names != _DIMS:
            raise ModelFileError(f"{path}: not the {part} part of a {GMR_KIND} model")
        parts.append((gmm, meta))
    (a, meta), (n, _) = parts
    fmax = meta.get("max_force_n")
    if not isinstance(fmax, float) or not fmax > 0.0:
        raise ModelFileError(f"{base}: max_force_n = {fmax!r}; expected a number > 0")
    return ForceGmrModel(a, n, np.asarray(meta.get("goal_m"), dtype=np.float64), fmax)
