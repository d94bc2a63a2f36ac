"""A learned skill: demonstrations → state-based and time-based GMMs and the goal-stable policy.

A skill file is two ``telerehab.gmm`` files (see :mod:`telerehab.learning.model_io`):

- ``NAME.npz``: the state-based model over [position (m), velocity (m/s)] (seed 003, §V), whose
  metadata holds ``kind = "telerehab.skill"``, ``skill_version``, the stable policy's parameters
  (``policy``: goal, start, gain, blend distance, speed floor), the training settings and the
  demonstrations it was learned from;
- ``NAME.time.npz``: the time-based model over [time since motion onset (s), position (m)]
  (seed 000, §III-D), named in the first file's ``time_model_file``.
"""

from __future__ import annotations

import dataclasses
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
from telerehab.learning.encodings import state_based, time_based
from telerehab.learning.errors import TrainingDataError
from telerehab.learning.gaussian_mixture import GaussianMixtureModel
from telerehab.learning.gmm_fit import fit_gmm
from telerehab.learning.gmr import GMR
from telerehab.learning.model_io import load_gmm, save_gmm
from telerehab.learning.model_selection import select_n_components
from telerehab.learning.stable_velocity_policy import StableBlendConfig, StableVelocityPolicy
from telerehab.validation import bounded, check_fields

F64 = NDArray[np.float64]
SKILL_KIND: Final = "telerehab.skill"
SKILL_VERSION: Final = 1
_STATE_DIMS: Final = (("position", "velocity"), ("m", "m/s"))
_TIME_DIMS: Final = (("time", "position"), ("s", "m"))
_POLICY_KEYS: Final = ("goal_m", "start_m", "gain_per_s", "blend_distance_m", "min_speed_m_s")

Selection = Literal["fixed", "bic", "heldout"]


@dataclass(frozen=True, slots=True)
class LearnConfig:
    """How demonstrations become a skill.

    Attributes:
        n_components_state: K of the [position, velocity] GMM (seed 003: 12).
        n_components_time: K of the [time, position] GMM (seed 000: 16).
        selection: ``fixed`` (use the K above), ``bic`` or ``heldout`` (choose K for the state
            model among ``candidates``, by BIC or by leave-one-demonstration-out likelihood).
        candidates: the K values tried when selecting.
        restarts: EM restarts per fit.
        reg_rel: covariance floor relative to each dimension's variance.
        tol_rel: convergence tolerance on the relative log-likelihood change.
        sample_rate_hz: the demonstrations are decimated to this rate for fitting [Hz]
            (1 kHz rows are strongly correlated; 100 Hz keeps every feature of a drawer motion).
        motion_threshold_m_s: rest before the motion starts and after it ends (speed below this)
            is cut from the training data [m/s]; the goal is still the demonstration's last
            position.
        goal_band_m: the motion ends at its arrival: the first sample after the speed peak that
            is slower than ``motion_threshold_m_s`` within this distance of the last position
            [m]. What follows (the rest at the goal, jitter included) is cut like the rest
            before the start; a demonstration that never arrives keeps everything up to its
            last sample faster than the threshold.
        blend: the stable policy's blend parameters.
        seed: seed of the fits' random initialisation.
    """

    n_components_state: int = bounded(12, ge=1, le=200)
    n_components_time: int = bounded(16, ge=1, le=200)
    selection: Selection = "fixed"
    candidates: tuple[int, ...] = bounded((4, 6, 8, 10, 12, 14, 16), ge=1, le=200)
    restarts: int = bounded(3, ge=1, le=200)
    reg_rel: float = bounded(1e-4, gt=0.0, lt=1.0)
    tol_rel: float = bounded(1e-6, gt=0.0, lt=1.0)
    sample_rate_hz: float = bounded(100.0, ge=1.0, le=10000.0)
    motion_threshold_m_s: float = bounded(0.002, ge=0.0)
    goal_band_m: float = bounded(0.001, ge=0.0, le=1.0)
    blend: StableBlendConfig = field(default_factory=StableBlendConfig)
    seed: int = bounded(0, ge=0)

    def __post_init__(self) -> None:
        try:
            check_fields(self)
            if not self.candidates:
                raise ConfigError("candidates = (): must name at least one K")
        except ConfigError as exc:
            raise ConfigError(f"learning: {exc}") from None


@dataclass(frozen=True, eq=False)
class Demonstration:
    """One demonstration as used for learning.

    Attributes:
        time_s: time since the motion started, shape (T,), [s] (decimated, rest cut).
        position_m: position along the task axis, shape (T,), [m].
        velocity_m_s: velocity, shape (T,), [m/s].
        start_m: the demonstration's first recorded position [m].
        final_m: its last recorded position [m] (the goal it demonstrates).
        source: where it came from (e.g. ``dataset/episodes/000003``).
    """

    time_s: F64
    position_m: F64
    velocity_m_s: F64
    start_m: float
    final_m: float
    source: str = ""


def demonstration_from_arrays(
    time_s: F64,
    position_m: F64,
    velocity_m_s: F64,
    cfg: LearnConfig,
    source: str = "",
) -> Demonstration:
    """Cut the rest before and after the motion (:func:`motion_span`), decimate to the rate.

    Args:
        time_s: sample times, shape (N,), increasing [s].
        position_m: positions, shape (N,) [m].
        velocity_m_s: velocities, shape (N,) [m/s].
        cfg: the learning settings.
        source: a name for messages.

    Returns:
        The demonstration.

    Raises:
        TrainingDataError: mismatched or non-finite arrays, or no motion faster than the
            threshold.
    """
    t = np.asarray(time_s, dtype=np.float64)
    x = np.asarray(position_m, dtype=np.float64)
    v = np.asarray(velocity_m_s, dtype=np.float64)
    if not (t.ndim == x.ndim == v.ndim == 1 and t.size == x.size == v.size and t.size >= 2):
        raise TrainingDataError(
            f"{source}: time, position and velocity must be 1-D of one length >= 2, got "
            f"{t.shape}, {x.shape}, {v.shape}"
        )
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(x)) and np.all(np.isfinite(v))):
        raise TrainingDataError(f"{source}: non-finite time, position or velocity")
    moving = np.abs(v) > cfg.motion_threshold_m_s
    if not moving.any():
        raise TrainingDataError(
            f"{source}: never moves faster than {cfg.motion_threshold_m_s * 1e3:.1f} mm/s"
        )
    i0, i1 = motion_span(x, v, cfg)
    period = float(np.median(np.diff(t)))
    step = max(1, round(1.0 / (cfg.sample_rate_hz * period)))
    sel = slice(i0, i1, step)
    return Demonstration(
        time_s=t[sel] - t[i0],
        position_m=x[sel].copy(),
        velocity_m_s=v[sel].copy(),
        start_m=float(x[0]),
        final_m=float(x[-1]),
        source=source,
    )


def motion_span(position_m: F64, velocity_m_s: F64, cfg: LearnConfig) -> tuple[int, int]:
    """The motion's samples ``[i0, i1)``: from the start's rest to the arrival at the goal.

    i0 is the first sample faster than ``cfg.motion_threshold_m_s``. i1 - 1 is the arrival:
    the first sample after the speed peak that is slower than the threshold and within
    ``cfg.goal_band_m`` of the last position. A jittery rest at the goal crosses the speed
    threshold again and again, so "the last sample faster than it" (the fallback, when there
    is no arrival) would keep all of it.

    Args:
        position_m: positions, shape (N,) [m].
        velocity_m_s: velocities, shape (N,) [m/s], faster than the threshold somewhere.
        cfg: the learning settings.

    Returns:
        (i0, i1) with i0 < i1.
    """
    speed = np.abs(velocity_m_s)
    moving = speed > cfg.motion_threshold_m_s
    i0 = int(np.argmax(moving))
    peak = i0 + int(np.argmax(speed[i0:]))
    arrived = ~moving[peak:] & (np.abs(position_m[peak:] - position_m[-1]) <= cfg.goal_band_m)
    if arrived.any():
        return i0, peak + int(np.argmax(arrived)) + 1
    return i0, int(moving.size - np.argmax(moving[::-1]))


@dataclass(frozen=True, eq=False)
class Skill:
    """A learned skill: both GMMs, the state-based GMR and its goal-stable policy.

    Attributes:
        state_model: GMM over [position (m), velocity (m/s)].
        time_model: GMM over [time since onset (s), position (m)].
        gmr: position → velocity regression of ``state_model``.
        time_gmr: time → position regression of ``time_model``.
        policy: the velocity policy the imitation follows.
        metadata: provenance (training settings, demonstrations, software version).
    """

    state_model: GaussianMixtureModel
    time_model: GaussianMixtureModel
    gmr: GMR
    time_gmr: GMR
    policy: StableVelocityPolicy
    metadata: Mapping[str, Any]

    @property
    def ood_log_marginal(self) -> float:
        """The lowest log p(position) of any training point.

        A query below it is farther from the demonstrations than any of their own samples: out
        of distribution.
        """
        return float(self.metadata["ood_log_marginal"])

    def policy_parameters(self) -> dict[str, float]:
        """The policy's parameters as stored in the file."""
        p = self.policy
        return {
            "goal_m": p.goal_m,
            "start_m": p.start_m,
            "gain_per_s": p.gain_per_s,
            "blend_distance_m": p.blend_distance_m,
            "min_speed_m_s": p.min_speed_m_s,
        }


def learn_skill(
    demos: Sequence[Demonstration],
    cfg: LearnConfig,
    *,
    metadata: Mapping[str, Any] | None = None,
) -> Skill:
    """Fit both GMMs and build the goal-stable policy from demonstrations.

    Args:
        demos: the demonstrations (at least 1; 2 for ``selection = "heldout"``).
        cfg: the learning settings.
        metadata: extra provenance to store (participant, modality, dataset…).

    Returns:
        The skill.

    Raises:
        TrainingDataError: no demonstrations, too few points, or a fit that never points at
            the goal.
    """
    if not demos:
        raise TrainingDataError("no demonstrations to learn from")
    rng = np.random.default_rng([cfg.seed, 12])
    enc = state_based([d.position_m for d in demos], [d.velocity_m_s for d in demos])
    k_state = cfg.n_components_state
    selection: dict[str, Any] = {"criterion": "fixed"}
    if cfg.selection != "fixed":
        chosen = select_n_components(
            enc.demos(),
            cfg.candidates,
            rng,
            criterion=cfg.selection,
            restarts=cfg.restarts,
            reg_rel=cfg.reg_rel,
            tol_rel=cfg.tol_rel,
        )
        k_state = chosen.n_components
        selection = {
            "criterion": chosen.criterion,
            "candidates": list(chosen.candidates),
            "scores": list(chosen.scores),
        }
    k_state = min(k_state, enc.data.shape[0])
    state_model = fit_gmm(
        enc.data,
        k_state,
        rng,
        restarts=cfg.restarts,
        reg_rel=cfg.reg_rel,
        tol_rel=cfg.tol_rel,
        dim_names=_STATE_DIMS[0],
        units=_STATE_DIMS[1],
    )
    tenc = time_based([d.time_s for d in demos], [d.position_m for d in demos])
    time_model = fit_gmm(
        tenc.data,
        min(cfg.n_components_time, tenc.data.shape[0]),
        rng,
        restarts=cfg.restarts,
        reg_rel=cfg.reg_rel,
        tol_rel=cfg.tol_rel,
        dim_names=_TIME_DIMS[0],
        units=_TIME_DIMS[1],
    )
    gmr = GMR(state_model, [0], [1])
    # The goal and start are the recorded end points, not the trimmed ones.
    ends = [np.array([d.start_m, *d.position_m, d.final_m]) for d in demos]
    policy = StableVelocityPolicy.from_demonstrations(gmr, ends, cfg.blend)
    meta = {
        "kind": SKILL_KIND,
        "ood_log_marginal": float(gmr.log_marginal(enc.data[:, :1]).min()),
        "skill_version": SKILL_VERSION,
        "software_version": __version__,
        "learn_config": _config_json(cfg),
        "selection": selection,
        "demonstrations": [
            {
                "source": d.source,
                "start_m": d.start_m,
                "final_m": d.final_m,
                "samples": int(d.position_m.size),
            }
            for d in demos
        ],
        **dict(metadata or {}),
    }
    return Skill(state_model, time_model, gmr, GMR(time_model, [0], [1]), policy, meta)


def _config_json(cfg: LearnConfig) -> dict[str, Any]:
    out = dataclasses.asdict(cfg)
    out["candidates"] = list(cfg.candidates)
    return out


def time_model_path(path: Path) -> Path:
    """Where the time-based model of the skill file ``path`` lives (``NAME.time.npz``)."""
    stem = path.name[:-4] if path.name.endswith(".npz") else path.name
    return path.with_name(f"{stem}.time.npz")


def save_skill(path: str | os.PathLike[str], skill: Skill) -> Path:
    """Write the skill's two model files atomically (the time model first).

    Args:
        path: the skill file, conventionally ``NAME.npz``.
        skill: what to store.

    Returns:
        The skill file's path.

    Raises:
        ModelFileError: a file cannot be written.
    """
    dest = Path(path)
    tpath = time_model_path(dest)
    save_gmm(
        tpath, skill.time_model, {"kind": "telerehab.skill.time_model", "skill_file": dest.name}
    )
    meta = dict(skill.metadata)
    meta["policy"] = skill.policy_parameters()
    meta["time_model_file"] = tpath.name
    return save_gmm(dest, skill.state_model, meta)


def _check_dims(src: Path, model: GaussianMixtureModel, dims: tuple[tuple[str, ...], ...]) -> None:
    if (model.dim_names, model.units) != dims:
        raise ModelFileError(
            f"{src}: dimensions {list(model.dim_names)} in {list(model.units)}; a skill needs "
            f"{list(dims[0])} in {list(dims[1])}"
        )


def load_skill(path: str | os.PathLike[str]) -> Skill:
    """Read and validate a skill written by :func:`save_skill`.

    Raises:
        ModelFileError: either file is missing or invalid (see
            :func:`telerehab.learning.model_io.load_gmm`), is not a skill, has the wrong
            dimensions, or its policy parameters are missing, non-finite or out of range; the
            message names the file and the problem.
    """
    src = Path(path)
    state_model, meta = load_gmm(src)
    if meta.get("kind") != SKILL_KIND:
        raise ModelFileError(
            f"{src}: metadata kind is {meta.get('kind')!r}, expected {SKILL_KIND!r}"
        )
    if meta.get("skill_version") != SKILL_VERSION:
        raise ModelFileError(
            f"{src}: skill_version {meta.get('skill_version')!r} is not supported "
            f"(supported: {SKILL_VERSION})"
        )
    _check_dims(src, state_model, _STATE_DIMS)
    params = meta.get("policy")
    if not isinstance(params, dict):
        raise ModelFileError(f"{src}: metadata has no 'policy' object")
    values: dict[str, float] = {}
    for key in _POLICY_KEYS:
        value = params.get(key)
        if (
            isinstance(value, bool)
            or not isinstance(value, int | float)
            or not math.isfinite(value)
        ):
            raise ModelFileError(f"{src}: policy.{key} = {value!r}; expected a finite number")
        values[key] = float(value)
    ood = meta.get("ood_log_marginal")
    if isinstance(ood, bool) or not isinstance(ood, int | float) or not math.isfinite(ood):
        raise ModelFileError(f"{src}: ood_log_marginal = {ood!r}; expected a finite number")
    tname = meta.get("time_model_file")
    if not isinstance(tname, str) or not tname or Path(tname).name != tname:
        raise ModelFileError(f"{src}: time_model_file = {tname!r}; expected a file name")
    tpath = src.with_name(tname)
    time_model, _ = load_gmm(tpath)
    _check_dims(tpath, time_model, _TIME_DIMS)
    gmr = GMR(state_model, [0], [1])
    try:
        policy = StableVelocityPolicy(gmr, **values)
    except ConfigError as exc:
        raise ModelFileError(f"{src}: policy parameters out of range: {exc}") from exc
    return Skill(state_model, time_model, gmr, GMR(time_model, [0], [1]), policy, meta)
