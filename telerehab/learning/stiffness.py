"""Per-Gaussian assistive stiffness by weighted least squares (seed 002, section II-C).

A GMM over the end-effector position gives each sample n the responsibilities w_i(x_n)
(eq. 3). With x_f the mean of the demonstration end points, X_n = x_f − x_n and F_n the force
measured at the wrist, the stiffness of component i along one axis is the WLS estimate

    K_i = (Xᵀ W_i X)⁻¹ Xᵀ W_i F = Σ_n w_in X_n F_n / Σ_n w_in X_n²,

done per axis (no cross-axis coupling, as in the paper), once on the assisted demonstrations
(K_A) and once on the unassisted ones (K_NA); the therapist's stiffness is K_T = K_A − K_NA
(eq. 5) and the robot reproduces f_T(x) = Σ_i w_i(x) K_Ti (x_f − x) (eq. 6), bounded by the
slave's force limit. That is the ``plain`` method.

The other methods add, one at a time (:data:`METHOD_SPECS`), the three changes of ``affine``:
an offset per component (F ≈ K_i (x_f − x) + c_i, so f_T gains Σ_i w_i c_Ti), a ridge on
Σ w X², and a one-sided bound of the reproduced force to [0, force limit]. Nothing clips K_T
or c_T themselves: with an offset, K_T may be ≤ 0 and the force may sit in the offsets, so
``offset``/``offset_ridge``/``affine`` are local affine force models, not stiffness models.
Why they exist: ``docs/learning.md``.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final, Literal

import numpy as np
from numpy.typing import NDArray

from telerehab import __version__
from telerehab.errors import ConfigError, ModelFileError
from telerehab.learning.errors import TrainingDataError
from telerehab.learning.gaussian_mixture import GaussianMixtureModel, component_log_densities
from telerehab.learning.gmm_fit import fit_gmm
from telerehab.learning.model_io import load_gmm, save_gmm
from telerehab.validation import bounded, check_fields

F64 = NDArray[np.float64]
StiffnessMethod = Literal["plain", "plain_clip", "offset", "offset_ridge", "affine"]
METHODS: Final[tuple[StiffnessMethod, ...]] = (
    "plain",
    "plain_clip",
    "offset",
    "offset_ridge",
    "affine",
)


@dataclass(frozen=True, slots=True)
class MethodSpec:
    """Which of the three changes to eq. 4–6 a method makes.

    Attributes:
        offset: fit F ≈ K (x_f − x) + c per component instead of F ≈ K (x_f − x).
        ridge: add ``ridge_rel`` × the largest Σ w X² to every Σ w X².
        assist_only: bound the reproduced force to [0, limit] instead of [−limit, limit].
    """

    offset: bool
    ridge: bool
    assist_only: bool


METHOD_SPECS: Final[Mapping[StiffnessMethod, MethodSpec]] = {
    "plain": MethodSpec(offset=False, ridge=False, assist_only=False),
    "plain_clip": MethodSpec(offset=False, ridge=False, assist_only=True),
    "offset": MethodSpec(offset=True, ridge=False, assist_only=False),
    "offset_ridge": MethodSpec(offset=True, ridge=True, assist_only=False),
    "affine": MethodSpec(offset=True, ridge=True, assist_only=True),
}
"""The ablation: ``plain`` is the paper's eq. 4–6, ``affine`` all three changes."""
STIFFNESS_KIND: Final = "telerehab.stiffness"
STIFFNESS_VERSION: Final = 1


@dataclass(frozen=True, slots=True)
class StiffnessConfig:
    """How the assistive stiffness is learned.

    Attributes:
        n_components: N_k of the position GMM (seed 002: 12).
        method: one of :data:`METHODS` (``plain``: the paper's eq. 4–6; the others: see
            :data:`METHOD_SPECS`).
        ridge_rel: ridge on Xᵀ W X relative to its largest value over components (used by
            the methods with ``ridge``).
        max_force_n: bound of the reproduced force [N] (the slave's force limit).
        restarts: EM restarts of the GMM fit.
        seed: seed of the GMM fit.
    """

    n_components: int = bounded(12, ge=1, le=200)
    method: StiffnessMethod = "affine"
    ridge_rel: float = bounded(1e-3, ge=0.0, lt=1.0)
    max_force_n: float = bounded(60.0, gt=0.0)
    restarts: int = bounded(3, ge=1, le=200)
    seed: int = bounded(0, ge=0)

    def __post_init__(self) -> None:
        try:
            check_fields(self)
        except ConfigError as exc:
            raise ConfigError(f"stiffness: {exc}") from None


@dataclass(frozen=True, eq=False)
class ForceDemo:
    """One demonstration's samples used for stiffness learning.

    Attributes:
        position_m: end-effector positions, shape (T, P) [m].
        force_n: wrist forces on the same axes, shape (T, P) [N].
        final_m: where the demonstration ended, shape (P,) [m] (assisted: the goal reached).
    """

    position_m: F64
    force_n: F64
    final_m: F64


def wls_stiffness(
    lever_m: F64, force_n: F64, weights: F64, *, affine: bool, ridge: float = 0.0
) -> tuple[F64, F64]:
    """Per-component, per-axis WLS stiffness (and offset when ``affine``).

    Args:
        lever_m: X = x_f − x, shape (N, P) [m].
        force_n: F, shape (N, P) [N].
        weights: w_in, shape (N, K) (responsibilities, each row sums to 1).
        affine: fit F ≈ K X + c (True) or F ≈ K X (False, seed 002).
        ridge: added to the lever-arm moment Σ w X² (regularisation) [m²].

    Returns:
        (K, c), each shape (K, P): stiffness [N/m] and offset [N] (zeros when not affine).

    Raises:
        TrainingDataError: a component has no weight, or no lever arm along an axis.
    """
    w = np.asarray(weights, dtype=np.float64)
    x = np.asarray(lever_m, dtype=np.float64)
    f = np.asarray(force_n, dtype=np.float64)
    s0 = w.sum(axis=0)[:, None]  # Σ w            (K, 1)
    if np.any(s0 <= 0.0):
        raise TrainingDataError("a GMM component has no weight on these demonstrations")
    sx = w.T @ x  # Σ w X       (K, P)
    sxx = w.T @ (x * x) + ridge  # Σ w X²  (K, P)
    sxf = w.T @ (x * f)  # Σ w X F   (K, P)
    sf = w.T @ f  # Σ w F        (K, P)
    if not affine:
        if np.any(sxx <= 0.0):
            raise TrainingDataError("no lever arm x_f − x on some component and axis")
        return sxf / sxx, np.zeros_like(sxf)
    # Normal equations of min Σ w (F − K X − c)²: [[Σwx², Σwx], [Σwx, Σw]] [K, c] = [Σwxf, Σwf].
    det = sxx * s0 - sx * sx
    if np.any(det <= 0.0):
        raise TrainingDataError("the lever arm x_f − x does not vary on some component and axis")
    k = (sxf * s0 - sx * sf) / det
    c = (sxx * sf - sx * sxf) / det
    return k, c


@dataclass(frozen=True, eq=False)
class StiffnessModel:
    """The learned assistive behaviour: where (GMM) and how hard (K_T, c_T) the therapist helps.

    Attributes:
        gmm: the GMM over position, dimensions ``position_0 … position_{P−1}`` [m].
        goal_m: x_f, shape (P,) [m].
        k_assisted, k_unassisted, k_therapist: K_A, K_NA, K_T, shape (K, P) [N/m].
        c_assisted, c_unassisted, c_therapist: offsets, shape (K, P) [N] (0 without
            ``offset``).
        method: how they were estimated.
        max_force_n: bound of the reproduced force [N].
        metadata: provenance.
    """

    gmm: GaussianMixtureModel
    goal_m: F64
    k_assisted: F64
    k_unassisted: F64
    k_therapist: F64
    c_assisted: F64
    c_unassisted: F64
    c_therapist: F64
    method: StiffnessMethod
    max_force_n: float
    metadata: Mapping[str, Any] = field(default_factory=dict)

    def weights(self, x_m: F64) -> F64:
        """Responsibilities w_i(x) of eq. (3), shape (M, K), for positions shape (M, P)."""
        return responsibilities(self.gmm, np.atleast_2d(np.asarray(x_m, dtype=np.float64)))

    def force_one(self, x_m: float) -> float:
        """:meth:`force_n` for one position along a single axis (P = 1), for the control tick.

        Same value as ``force_n([[x_m]])`` (log-domain weights from precomputed per-component
        constants), without the batch call's overhead.
        """
        c = self._scalar_constants()
        z = x_m - c[0]
        log_w = c[1] - c[2] * z * z  # log π_i N(x; μ_i, σ_i²) up to a shared constant
        w = np.exp(log_w - log_w.max())
        w /= w.sum()
        f = float((self.goal_m[0] - x_m) * (w @ c[3]) + w @ c[4])
        return min(max(f, self.lower_bound_n), self.max_force_n)

    @property
    def lower_bound_n(self) -> float:
        """The smallest force reproduced [N]: 0 for ``assist_only`` methods, else −limit."""
        return 0.0 if METHOD_SPECS[self.method].assist_only else -self.max_force_n

    def _scalar_constants(self) -> tuple[F64, F64, F64, F64, F64]:
        cached = self.__dict__.get("_scalar")
        if cached is None:
            if self.gmm.n_dims != 1:
                raise ConfigError(f"force_one needs a 1-D model, this one has {self.gmm.n_dims}")
            mu = self.gmm.means[:, 0].copy()
            var = self.gmm.covariances[:, 0, 0].copy()
            log_norm = np.log(self.gmm.priors) - 0.5 * np.log(var)
            cached = (
                mu,
                log_norm,
                0.5 / var,
                self.k_therapist[:, 0].copy(),
                self.c_therapist[:, 0].copy(),
            )
            object.__setattr__(self, "_scalar", cached)
        return cached

    def force_n(self, x_m: F64) -> F64:
        """Eq. (6) plus the offsets, bounded to [:attr:`lower_bound_n`, limit]: (M, P) → (M, P).

        Only the total force is bounded; K_T and c_T are used as fitted.
        """
        spring, offset = self.force_parts_n(x_m)
        out: F64 = np.clip(spring + offset, self.lower_bound_n, self.max_force_n)
        return out

    def force_parts_n(self, x_m: F64) -> tuple[F64, F64]:
        """The unbounded f_T split into Σ w K_T (x_f − x) and Σ w c_T, each (M, P) [N]."""
        x = np.atleast_2d(np.asarray(x_m, dtype=np.float64))
        w = self.weights(x)
        spring: F64 = (self.goal_m[None, :] - x) * (w @ self.k_therapist)
        offset: F64 = w @ self.c_therapist
        return spring, offset


def responsibilities(gmm: GaussianMixtureModel, x: F64) -> F64:
    """w_i = π_i N(x|μ_i, Σ_i) / Σ_k π_k N(x|μ_k, Σ_k) in the log domain, shape (M, K)."""
    log_r = component_log_densities(x, gmm.means, gmm.covariances).T + np.log(gmm.priors)[None, :]
    log_r -= log_r.max(axis=1, keepdims=True)
    r = np.exp(log_r)
    out: F64 = r / r.sum(axis=1, keepdims=True)
    return out


def fit_stiffness(
    assisted: Sequence[ForceDemo],
    unassisted: Sequence[ForceDemo],
    cfg: StiffnessConfig,
    *,
    metadata: Mapping[str, Any] | None = None,
) -> StiffnessModel:
    """Learn K_A, K_NA and K_T per component and axis (seed 002, section II-C).

    The GMM is fitted on the positions of all demonstrations (assisted and unassisted, as in
    the paper: "a GMM is trained using all demonstrations"); x_f is the mean end point of the
    assisted ones.

    Raises:
        TrainingDataError: no demonstrations of either kind, mismatched shapes.
    """
    if not assisted or not unassisted:
        raise TrainingDataError("need assisted and unassisted demonstrations")
    widths = {d.position_m.shape[1] for d in (*assisted, *unassisted)}
    widths |= {d.force_n.shape[1] for d in (*assisted, *unassisted)}
    if len(widths) != 1:
        raise TrainingDataError(f"positions and forces must share one width, got {widths}")
    p = widths.pop()
    for d in (*assisted, *unassisted):
        if d.position_m.shape != d.force_n.shape:
            raise TrainingDataError(
                f"positions {d.position_m.shape} and forces {d.force_n.shape} differ"
            )
    xa = np.concatenate([d.position_m for d in assisted])
    fa = np.concatenate([d.force_n for d in assisted])
    xn = np.concatenate([d.position_m for d in unassisted])
    fn = np.concatenate([d.force_n for d in unassisted])
    goal = np.mean([d.final_m for d in assisted], axis=0)
    names = tuple(f"position_{j}" for j in range(p)) if p > 1 else ("position",)
    gmm = fit_gmm(
        np.concatenate([xa, xn]),
        cfg.n_components,
        np.random.default_rng([cfg.seed, 2]),
        restarts=cfg.restarts,
        dim_names=names,
        units=("m",) * p,
    )
    spec = METHOD_SPECS[cfg.method]
    affine = spec.offset
    wa = responsibilities(gmm, xa)
    wn = responsibilities(gmm, xn)
    la, ln = goal - xa, goal - xn
    ridge = 0.0
    if spec.ridge and cfg.ridge_rel > 0.0:
        ridge = cfg.ridge_rel * float(max((wa.T @ (la * la)).max(), (wn.T @ (ln * ln)).max()))
    ka, ca = wls_stiffness(la, fa, wa, affine=affine, ridge=ridge)
    kn, cn = wls_stiffness(ln, fn, wn, affine=affine, ridge=ridge)
    kt, ct = ka - kn, ca - cn
    meta = {
        "kind": STIFFNESS_KIND,
        "stiffness_version": STIFFNESS_VERSION,
        "software_version": __version__,
        "assisted_demos": len(assisted),
        "unassisted_demos": len(unassisted),
        **dict(metadata or {}),
    }
    return StiffnessModel(gmm, goal, ka, kn, kt, ca, cn, ct, cfg.method, cfg.max_force_n, meta)


_ARRAYS: Final = (
    "k_assisted",
    "k_unassisted",
    "k_therapist",
    "c_assisted",
    "c_unassisted",
    "c_therapist",
)


def save_stiffness(path: str | os.PathLike[str], model: StiffnessModel) -> Path:
    """Write the model as one ``telerehab.gmm`` file whose metadata holds x_f, K and c arrays."""
    meta = dict(model.metadata)
    meta.update(
        method=model.method,
        max_force_n=model.max_force_n,
        goal_m=model.goal_m.tolist(),
        units={"k": "N/m", "c": "N", "goal_m": "m"},
        **{name: getattr(model, name).tolist() for name in _ARRAYS},
    )
    return save_gmm(path, model.gmm, meta)


def load_stiffness(path: str | os.PathLike[str]) -> StiffnessModel:
    """Read and validate a stiffness model.

    Raises:
        ModelFileError: the file is not a valid GMM file (see ``load_gmm``), not a stiffness
            model, or an array has the wrong shape or non-finite values; the message names the
            file and the field.
    """
    src = Path(path)
    gmm, meta = load_gmm(src)
    if meta.get("kind") != STIFFNESS_KIND or meta.get("stiffness_version") != STIFFNESS_VERSION:
        raise ModelFileError(
            f"{src}: not a {STIFFNESS_KIND} v{STIFFNESS_VERSION} model (kind "
            f"{meta.get('kind')!r}, version {meta.get('stiffness_version')!r})"
        )
    k, p = gmm.n_components, gmm.n_dims

    def array(name: str, shape: tuple[int, ...]) -> F64:
        try:
            a = np.asarray(meta.get(name), dtype=np.float64)
        except (TypeError, ValueError):
            raise ModelFileError(f"{src}: {name} is not numeric") from None
        if a.shape != shape or not np.all(np.isfinite(a)):
            raise ModelFileError(
                f"{src}: {name} must be finite with shape {shape}, got "
                f"{json.dumps(meta.get(name))[:80]}"
            )
        return a

    method = meta.get("method")
    if method not in METHODS:
        raise ModelFileError(f"{src}: method = {method!r}; available: {', '.join(METHODS)}")
    fmax = meta.get("max_force_n")
    if (
        isinstance(fmax, bool)
        or not isinstance(fmax, int | float)
        or not (math.isfinite(fmax) and fmax > 0)
    ):
        raise ModelFileError(f"{src}: max_force_n = {fmax!r}; expected a number > 0")
    arrays = {name: array(name, (k, p)) for name in _ARRAYS}
    return StiffnessModel(
        gmm,
        array("goal_m", (p,)),
        method=method,
        max_force_n=float(fmax),
        metadata=meta,
        **arrays,
    )
