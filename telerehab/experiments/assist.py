"""Seed 002: learn the therapist's assistive force; the robot then assists the patient alone.

Over 600 lines: the run, scoring, winners and report of both therapist populations share
the ablation table and metric constants; splitting them into plan, run and report modules (as
the delay sweep has) is left for the next change to this experiment.

Two simulated therapist populations demonstrate (``affine_spring``: an arm spring aimed past
the goal, the shape of the affine fit; ``velocity_reaction``: a delayed, saturating reaction to
the speed shortfall, shaped like no method). For each, six methods are learned from the same
demonstrations (the ablation :data:`ABLATION`) and each reproduces the task with the patient
alone. Every run is scored twice on a position grid while opening: the paper's net force
(wrist + robot) against the mean assisted net force, and the reproduced f_T against the
therapist's own recorded hand force; and by how far short of the goal it ended.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final, Literal, Protocol

import numpy as np
from numpy.typing import NDArray

from telerehab.config.slave import SlaveConfig
from telerehab.data import Dataset, EpisodeMeta
from telerehab.errors import ConfigError
from telerehab.experiments import figures
from telerehab.experiments.demonstrations import RMKT_COLUMNS, run_rmkt_trial, session_config
from telerehab.experiments.report_json import write_report
from telerehab.learning.force_gmr import fit_force_gmr, load_force_gmr, save_force_gmr
from telerehab.learning.stiffness import (
    METHODS,
    ForceDemo,
    StiffnessConfig,
    StiffnessModel,
    fit_stiffness,
    load_stiffness,
    save_stiffness,
)
from telerehab.teleoperator.operators.assist import (
    AssistingTherapist,
    AssistParams,
    Phase,
    PullAndRelease,
    VelocityReactionParams,
    VelocityReactionTherapist,
)
from telerehab.teleoperator.operators.base import Operator, OperatorView
from telerehab.validation import bounded, check_fields

if TYPE_CHECKING:
    from telerehab.viz import Sink

F64 = NDArray[np.float64]
Population = Literal["affine_spring", "velocity_reaction"]
POPULATIONS: Final[tuple[Population, ...]] = ("affine_spring", "velocity_reaction")
ABLATION: Final[tuple[str, ...]] = (*METHODS, "force_gmr")
METHOD_NOTES: Final[Mapping[str, str]] = {
    "plain": "eq. 4–6: F ≈ K (x_f − x) per component; f_T bounded to ±limit",
    "plain_clip": "plain, f_T bounded to [0, limit] (one-sided clip)",
    "offset": "F ≈ K (x_f − x) + c per component; ±limit",
    "offset_ridge": "offset + ridge on Σ w X²; ±limit",
    "affine": "offset + ridge + one-sided clip (the earlier 'improved')",
    "force_gmr": "baseline: GMR(F | x) assisted − GMR(F | x) unassisted; ±limit",
}
POPULATION_NOTES: Final[Mapping[str, str]] = {
    "affine_spring": "steps in once the drawer slows; arm spring k (aim − x) − d v aimed "
    "100 mm past the full opening (affine in x: the shape of the offset fits)",
    "velocity_reaction": "reacts after a 0.18 s delay to the speed shortfall against a "
    "desired profile, proportional + accumulated effort, muscle lag, 30 N saturation "
    "(no spring in x: shaped like no method)",
}
ASSIST_COLUMNS: Final = (*RMKT_COLUMNS, "assist_phase", "assist_force_n")
"""An assist episode: the RMKT columns, the therapist's phase (0 alone, 1 pushing, 2 released)
and the force the robot itself applied (0 in demonstrations)."""
PAPER: Final = {"mae_n": 1.8763, "ae_max_n": 8.012, "rho": 0.4034}
REACH_TOLERANCE_M: Final = 0.005
HELPING_FRACTION: Final = 0.1
"""The grid points where the therapist's mean hand force is at least this share of its peak
are where they help; ``rho_helping`` is ρ over those only (not dominated by the step in)."""
_FIT_RATE_HZ: Final = 100.0
_POPULATION_STREAM: Final[Mapping[str, tuple[int, ...]]] = {
    "affine_spring": (),
    "velocity_reaction": (1,),
}
_METRICS: Final = ("mae_n", "ae_max_n", "rho", "rho_helping")


def seed002_slave_config(base: SlaveConfig) -> SlaveConfig:
    """The seed 002 task on ``base``: a closing spring and a patient spring of equal stiffness.

    Closing spring 40 N/m (relaxed when shut), patient 40 N/m relaxed at the full opening: alone
    the patient stops near the middle (with the drawer's friction, 117–132 mm). The drawer holds
    nothing (0.5 N friction: seed 002 has a spring, not objects). RMKT impedance control.
    """
    return dataclasses.replace(
        base,
        drawer=dataclasses.replace(base.drawer, closing_spring_n_m=40.0, coulomb_friction_n=0.5),
        patient=dataclasses.replace(
            base.patient,
            enabled=True,
            stiffness_n_m=40.0,
            rest_position_m=0.25,
            active_effort_n=0.0,
        ),
        controller=dataclasses.replace(base.controller, mode="rmkt_impedance"),
    )


@dataclass(frozen=True, slots=True)
class AssistConfig:
    """What the assist experiment runs.

    Attributes:
        assisted: assisted demonstrations per population (seed 002: 3).
        unassisted: unassisted demonstrations (patient alone, then pulled open and released).
        runs: robot-assisted reproductions per method, each with the patient's spring varied
            by ±10 % (a patient is not the same every day).
        seed: the experiment's seed.
        assisted_s: length of an assisted demonstration [s].
        unassisted_s: length of an unassisted one [s] (the pull starts at 4 s).
        reproduction_s: length of a reproduction [s].
        populations: which simulated therapist populations demonstrate (each on its own
            random stream, so choosing one gives the same figures as choosing both).
        therapist: the ``affine_spring`` therapist (also the one who pulls and releases).
        velocity_therapist: the ``velocity_reaction`` therapist.
        stiffness: the learning settings (its ``method`` is ignored: all of them are run).
    """

    assisted: int = bounded(3, ge=1, le=100)
    unassisted: int = bounded(3, ge=1, le=100)
    runs: int = bounded(3, ge=1, le=100)
    seed: int = 0
    assisted_s: float = bounded(12.0, gt=0.0, le=600.0)
    unassisted_s: float = bounded(10.0, gt=0.0, le=600.0)
    reproduction_s: float = bounded(15.0, gt=0.0, le=600.0)
    populations: tuple[Population, ...] = POPULATIONS
    therapist: AssistParams = field(default_factory=AssistParams)
    velocity_therapist: VelocityReactionParams = field(default_factory=VelocityReactionParams)
    stiffness: StiffnessConfig = field(default_factory=StiffnessConfig)

    def __post_init__(self) -> None:
        try:
            check_fields(self)
            if not self.populations or len(set(self.populations)) != len(self.populations):
                raise ConfigError(
                    f"populations = {self.populations!r}: must be distinct, at least one of "
                    f"{', '.join(POPULATIONS)}"
                )
        except ConfigError as exc:
            raise ConfigError(f"assist: {exc}") from None


class AssistModel(Protocol):
    """What a reproduction needs of a learned model: f_T at one position, per tick."""

    def force_one(self, x_m: float) -> float:
        """The robot's assistive force at grip position ``x_m`` [m] → [N]."""
        ...


def _run(
    cfg: SlaveConfig,
    operator: Operator,
    duration_s: float,
    *,
    model: AssistModel | None = None,
    dataset: Dataset | None = None,
    meta: EpisodeMeta | None = None,
) -> dict[str, F64]:
    rows: list[tuple[float, ...]] = []
    last = [0.0]

    def assist(x_m: float) -> float:
        assert model is not None
        last[0] = model.force_one(x_m)
        return last[0]

    def extra() -> tuple[float, ...]:
        return (float(getattr(operator, "phase", Phase.ALONE)), last[0])

    record: Callable[[tuple[float, ...]], None] = rows.append
    if dataset is not None and meta is not None:
        with dataset.begin_episode(meta, ASSIST_COLUMNS) as rec:

            def both(row: tuple[float, ...]) -> None:
                rec.append_row(row)
                rows.append(row)

            run_rmkt_trial(
                cfg,
                operator,
                duration_s,
                both,
                assist=assist if model is not None else None,
                extra=extra,
            )
    else:
        run_rmkt_trial(
            cfg,
            operator,
            duration_s,
            record,
            assist=assist if model is not None else None,
            extra=extra,
        )
    table = np.asarray(rows)
    return {c: table[:, i] for i, c in enumerate(ASSIST_COLUMNS)}


class _Nobody(Operator):
    """No therapist: the patient and the robot alone."""

    phase = Phase.ALONE

    def reset(self) -> None:
        """Nothing to forget."""

    def hand_force_n(self, view: OperatorView) -> float:
        """No hand on the handle."""
        return 0.0


def _demo(sig: dict[str, F64], mask: F64) -> ForceDemo:
    step = round(1.0 / (_FIT_RATE_HZ * float(np.median(np.diff(sig["time_s"])))))
    x = sig["s_m"][mask][::step, None]
    f = sig["force_n"][mask][::step, None]
    return ForceDemo(x, f, np.array([sig["s_m"][-1]]))


def opening_profile(sig: dict[str, F64], values: F64, grid_m: F64) -> F64:
    """``values`` against position while opening, on ``grid_m``.

    Samples moving in the opening direction faster than 1 mm/s, sorted by position and
    interpolated onto ``grid_m``; NaN outside the positions the run covered.
    """
    moving = sig["sd_m_s"] > 0.001
    x = sig["s_m"][moving]
    order = np.argsort(x, kind="stable")
    out: F64 = np.interp(grid_m, x[order], values[moving][order], left=np.nan, right=np.nan)
    return out


def net_force_profile(sig: dict[str, F64], grid_m: F64) -> F64:
    """Net force (wrist force + the robot's own assistive force) against position while opening."""
    return opening_profile(sig, sig["force_n"] + sig["assist_force_n"], grid_m)


def assistance_profile(sig: dict[str, F64], grid_m: F64, *, robot: bool) -> F64:
    """The assistance against position while opening: the robot's f_T or the therapist's hand."""
    return opening_profile(sig, sig["assist_force_n" if robot else "hand_force_n"], grid_m)


def force_metrics(
    reproduced: F64, reference: F64, helping: NDArray[np.bool_] | None = None
) -> dict[str, float]:
    """MAE, maximum absolute error and Pearson's ρ over the grid points both define.

    With ``helping``, also ``rho_helping``: ρ over those of the points that lie in it.
    """
    ok = np.isfinite(reproduced) & np.isfinite(reference)
    out = {"mae_n": math.nan, "ae_max_n": math.nan, "rho": math.nan, "points": int(ok.sum())}
    if helping is not None:
        out["rho_helping"] = _rho(reproduced, reference, ok & helping)
    if ok.sum() < 3:
        return out
    err = np.abs(reproduced[ok] - reference[ok])
    out.update(mae_n=float(err.mean()), ae_max_n=float(err.max()))
    out["rho"] = _rho(reproduced, reference, ok)
    return out


def _rho(a: F64, b: F64, mask: NDArray[np.bool_]) -> float:
    if mask.sum() < 3 or np.ptp(a[mask]) == 0.0 or np.ptp(b[mask]) == 0.0:
        return math.nan
    return float(np.corrcoef(a[mask], b[mask])[0, 1])


def _mean(values: Sequence[float]) -> float:
    finite = [v for v in values if math.isfinite(v)]
    return float(np.mean(finite)) if finite else math.nan


def run_assist_experiment(
    out: Path,
    cfg: AssistConfig,
    base: SlaveConfig,
    *,
    progress: Callable[[str], None] | None = None,
    sink: Sink | None = None,
) -> dict[str, Any]:
    """Per population: demonstrate, learn every method, reproduce; write the report and figures.

    Writes ``report.json``, ``report.md`` and, per population, ``<population>/`` with the
    dataset, ``models/``, ``reproduction/`` and ``figures/``.

    Returns:
        The report (also in ``out/report.json``; no wall-clock values, so a seed repeats it).
    """
    note = progress or (lambda _m: None)
    slave_cfg = seed002_slave_config(dataclasses.replace(base, seed=cfg.seed))
    out.mkdir(parents=True, exist_ok=True)
    ablation: dict[str, list[dict[str, Any]]] = {}
    populations: dict[str, dict[str, Any]] = {}
    for pop in cfg.populations:
        ablation[pop], populations[pop] = _population(
            out / pop, pop, cfg, slave_cfg, _prefixed(note, pop), sink
        )
    report = {
        "experiment": "assist",
        "seed": cfg.seed,
        "assisted_demonstrations": cfg.assisted,
        "unassisted_demonstrations": cfg.unassisted,
        "runs": cfg.runs,
        "n_components": cfg.stiffness.n_components,
        "force_limit_n": slave_cfg.safety.max_force_n,
        "reach_tolerance_mm": 1e3 * REACH_TOLERANCE_M,
        "comparison": {
            "net": "net force (wrist + robot assistance) against position while opening, each "
            "reproduction run against the mean of the assisted demonstrations (the paper's "
            "Fig. 8 metric); an ablation row is the mean over its runs",
            "vs_therapist": "the robot's f_T against the therapist's own hand force (mean of "
            "the assisted demonstrations), against position while opening",
            "rho_helping": f"ρ over the grid points where the therapist's mean hand force is "
            f"≥ {HELPING_FRACTION:.0%} of its peak (not dominated by the step in)",
            "goal_shortfall_mm": "x_f − final position [mm], mean over runs (negative: past x_f)",
        },
        "methods": dict(METHOD_NOTES),
        "ablation": ablation,
        "populations": populations,
        "paper": PAPER,
    }
    return write_report(out, report, report_markdown(report))


def _prefixed(note: Callable[[str], None], prefix: str) -> Callable[[str], None]:
    return lambda message: note(f"{prefix}: {message}")


def _assisting(
    pop: Population, cfg: AssistConfig, rng: np.random.Generator, full_m: float
) -> Operator:
    if pop == "affine_spring":
        return AssistingTherapist(cfg.therapist.vary(rng), full_m, rng, 1e-3)
    return VelocityReactionTherapist(cfg.velocity_therapist.vary(rng), full_m, rng, 1e-3)


def _population(
    folder: Path,
    pop: Population,
    cfg: AssistConfig,
    slave_cfg: SlaveConfig,
    note: Callable[[str], None],
    sink: Sink | None,
) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """One population's demonstrations, models and reproductions: (ablation rows, details)."""
    for sub in ("models", "reproduction", "figures"):
        (folder / sub).mkdir(parents=True, exist_ok=True)
    dataset = Dataset.create(folder / "dataset")
    rng = np.random.default_rng([cfg.seed, 2002, *_POPULATION_STREAM[pop]])
    full = 0.25
    config_json = {**session_config_json(slave_cfg, cfg), "population": pop}
    assisted: list[dict[str, F64]] = []
    unassisted: list[dict[str, F64]] = []
    for k in range(cfg.assisted + cfg.unassisted):
        kind = "assisted" if k < cfg.assisted else "unassisted"
        op: Operator = (
            _assisting(pop, cfg, rng, full)
            if kind == "assisted"
            else PullAndRelease(cfg.therapist.vary(rng), full, rng, 1e-3)
        )
        meta = EpisodeMeta(
            participant=1,
            modality="rmkt",
            trial=k,
            control_period_s=1e-3,
            seed=cfg.seed,
            link_profile={"link": "none"},
            config={**config_json, "demonstration": kind},
        )
        duration = cfg.assisted_s if kind == "assisted" else cfg.unassisted_s
        sig = _run(slave_cfg, op, duration, dataset=dataset, meta=meta)
        (assisted if kind == "assisted" else unassisted).append(sig)
        note(f"{kind} demonstration {k + 1}")
    a_demos = [_demo(s, np.ones(s["s_m"].size, bool)) for s in assisted]
    # Unassisted samples: the patient alone, before the pull and after the release.
    u_demos = [_demo(s, s["assist_phase"] != float(Phase.HELPING)) for s in unassisted]
    patient_scales = np.exp(0.1 * np.clip(rng.standard_normal(cfg.runs), -2.0, 2.0))
    grid = np.linspace(0.02, full - 0.005, 200)
    mean_net = np.nanmean([net_force_profile(s, grid) for s in assisted], axis=0)
    mean_hand = np.nanmean([assistance_profile(s, grid, robot=False) for s in assisted], axis=0)
    helping = np.nan_to_num(mean_hand, nan=0.0) >= HELPING_FRACTION * float(np.nanmax(mean_hand))
    fmax = slave_cfg.safety.max_force_n
    models: dict[str, AssistModel] = {}
    details: dict[str, dict[str, Any]] = {}
    for smethod in METHODS:
        scfg = dataclasses.replace(cfg.stiffness, method=smethod, seed=cfg.seed, max_force_n=fmax)
        fitted = fit_stiffness(a_demos, u_demos, scfg, metadata={"seed": cfg.seed})
        path = save_stiffness(folder / "models" / f"stiffness_{smethod}.npz", fitted)
        stiff = load_stiffness(path)
        models[smethod] = stiff
        details[smethod] = {
            **_stiffness_summary(stiff, grid, helping),
            "model": f"{pop}/models/stiffness_{smethod}.npz",
        }
    gmr = fit_force_gmr(
        a_demos,
        u_demos,
        cfg.stiffness.n_components,
        fmax,
        seed=cfg.seed,
        restarts=cfg.stiffness.restarts,
    )
    save_force_gmr(folder / "models", gmr)
    models["force_gmr"] = load_force_gmr(folder / "models")
    details["force_gmr"] = {"model": f"{pop}/models/force_gmr_{{assisted,unassisted}}.npz"}
    goal = float(gmr.goal_m[0])
    rows: list[dict[str, Any]] = []
    reproductions: dict[str, list[dict[str, F64]]] = {}
    for method in ABLATION:
        runs: list[dict[str, Any]] = []
        reproductions[method] = []
        for r, scale in enumerate(patient_scales):
            pcfg = dataclasses.replace(
                slave_cfg,
                patient=dataclasses.replace(
                    slave_cfg.patient, stiffness_n_m=slave_cfg.patient.stiffness_n_m * float(scale)
                ),
            )
            sig = _run(pcfg, _Nobody(), cfg.reproduction_s, model=models[method])
            np.savez(folder / "reproduction" / f"{method}_run{r + 1}.npz", **sig)  # type: ignore[arg-type]
            reproductions[method].append(sig)
            final = float(sig["s_m"][-1])
            runs.append(
                {
                    "run": r + 1,
                    "patient_stiffness_n_m": float(pcfg.patient.stiffness_n_m),
                    "final_position_m": final,
                    "goal_shortfall_mm": 1e3 * (goal - final),
                    "reached": abs(final - goal) <= REACH_TOLERANCE_M,
                    "max_assist_force_n": float(np.abs(sig["assist_force_n"]).max()),
                    **force_metrics(net_force_profile(sig, grid), mean_net, helping),
                    "vs_therapist": force_metrics(
                        assistance_profile(sig, grid, robot=True), mean_hand, helping
                    ),
                }
            )
            note(f"{method} reproduction {r + 1}")
        shortfalls = [x["goal_shortfall_mm"] for x in runs]
        rows.append(
            {
                "method": method,
                "description": METHOD_NOTES[method],
                **{m: _mean([x[m] for x in runs]) for m in _METRICS},
                "goal_shortfall_mm": _mean(shortfalls),
                "goal_shortfall_mm_max": max(shortfalls),
                "reached_runs": sum(bool(x["reached"]) for x in runs),
                "max_assist_force_n": max(x["max_assist_force_n"] for x in runs),
                "vs_therapist": {m: _mean([x["vs_therapist"][m] for x in runs]) for m in _METRICS},
                **details[method],
                "runs": runs,
            }
        )
    alone = [float(s["s_m"][np.asarray(s["assist_phase"]) == 0.0][-1]) for s in unassisted]
    info = {
        "therapist": POPULATION_NOTES[pop],
        "goal_m": goal,
        "assisted_final_m": [float(s["s_m"][-1]) for s in assisted],
        "patient_alone_stops_m": alone,
        "therapist_peak_hand_force_n": float(np.nanmax(mean_hand)),
        "helping_from_m": float(grid[helping][0]) if helping.any() else math.nan,
        "winners": winners(rows),
    }
    _figures(
        folder / "figures", models, assisted, unassisted, reproductions, grid, mean_net, mean_hand
    )
    if sink is not None:
        _log(sink, pop, assisted, unassisted, reproductions)
    return rows, info


def _stiffness_summary(
    model: StiffnessModel, grid: F64, helping: NDArray[np.bool_]
) -> dict[str, Any]:
    """K_T, c_T, how many K_T ≤ 0, and the share of |f_T| the offsets carry where they help."""
    spring, offset = model.force_parts_n(grid[:, None])
    s, c = np.abs(spring[helping, 0]), np.abs(offset[helping, 0])
    total = float((s + c).sum())
    return {
        "k_therapist_n_m": model.k_therapist[:, 0].tolist(),
        "c_therapist_n": model.c_therapist[:, 0].tolist(),
        "component_means_m": model.gmm.means[:, 0].tolist(),
        "k_therapist_nonpositive": int((model.k_therapist[:, 0] <= 0.0).sum()),
        "max_abs_offset_n": float(np.abs(model.c_therapist).max()),
        "offset_share": float(c.sum()) / total if total > 0.0 else 0.0,
    }


_RANKING: Final = (
    ("mae_n", "net MAE", "min"),
    ("ae_max_n", "net AE_max", "min"),
    ("rho", "net ρ", "max"),
    ("rho_helping", "net ρ where the therapist helps", "max"),
    ("vs_therapist.mae_n", "f_T vs therapist MAE", "min"),
    ("vs_therapist.ae_max_n", "f_T vs therapist AE_max", "min"),
    ("vs_therapist.rho", "f_T vs therapist ρ", "max"),
    ("vs_therapist.rho_helping", "f_T vs therapist ρ where they help", "max"),
    ("goal_shortfall_mm", "|goal shortfall|", "abs_min"),
)


def _value(row: Mapping[str, Any], key: str) -> float:
    head, _, tail = key.partition(".")
    v = row[head][tail] if tail else row[head]
    return float(v) if v is not None else math.nan


def winners(rows: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per metric, the best method, its value and the runner-up (ties: the earlier row)."""
    out: dict[str, dict[str, Any]] = {}
    for key, label, sense in _RANKING:
        scored = []
        for row in rows:
            v = _value(row, key)
            if math.isfinite(v):
                score = -v if sense == "max" else abs(v) if sense == "abs_min" else v
                scored.append((score, row["method"], v))
        scored.sort(key=lambda t: t[0])  # stable: ties keep the ablation's order
        if scored:
            best = scored[0]
            second = scored[1] if len(scored) > 1 else None
            out[key] = {
                "label": label,
                "method": best[1],
                "value": best[2],
                "runner_up": second[1] if second else None,
                "runner_up_value": second[2] if second else None,
            }
    return out


def session_config_json(slave_cfg: SlaveConfig, cfg: AssistConfig) -> dict[str, Any]:
    """The slave config and the experiment's settings, as JSON for the episodes."""
    from telerehab.config.master import MasterConfig

    base = session_config(MasterConfig(seed=cfg.seed), slave_cfg)
    base["assist"] = json.loads(json.dumps(dataclasses.asdict(cfg), default=str))
    return base


_STYLES: Final[Mapping[str, str]] = {
    "plain": "--g",
    "plain_clip": ":g",
    "offset": "--c",
    "offset_ridge": ":c",
    "affine": "--m",
    "force_gmr": "-.k",
}


def _figures(
    folder: Path,
    models: Mapping[str, AssistModel],
    assisted: list[dict[str, F64]],
    unassisted: list[dict[str, F64]],
    reproductions: Mapping[str, list[dict[str, F64]]],
    grid: F64,
    mean_net: F64,
    mean_hand: F64,
) -> None:
    plain = models["plain"]
    assert isinstance(plain, StiffnessModel)
    xs = [s["s_m"] for s in (*assisted, *unassisted)]
    figures.components_figure(
        folder / "fig6_components.png",
        xs,
        plain.gmm.priors,
        plain.gmm.means[:, 0],
        plain.gmm.covariances[:, 0, 0],
    )
    panels = []
    for method in ("plain", "affine"):
        model = models[method]
        assert isinstance(model, StiffnessModel)
        sig = reproductions[method][0]
        panels.append(
            (method, sig["time_s"], sig["assist_force_n"], model.weights(sig["s_m"][:, None]))
        )
    figures.assist_force_figure(folder / "fig7_assist_force.png", panels)
    curves: list[tuple[str, F64, str]] = [
        (
            "unassisted (mean)",
            np.nanmean([_profile_any(s, grid) for s in unassisted], axis=0),
            ":r",
        ),
        ("therapist-assisted (mean)", mean_net, "-b"),
    ]
    hand: list[tuple[str, F64, str]] = [("therapist's hand (mean)", mean_hand, "-b")]
    for method in ABLATION:
        sig = reproductions[method][0]
        curves.append((f"robot-assisted, {method}", net_force_profile(sig, grid), _STYLES[method]))
        hand.append(
            (f"robot f_T, {method}", assistance_profile(sig, grid, robot=True), _STYLES[method])
        )
    figures.net_force_figure(folder / "fig8_net_force.png", grid, curves)
    figures.net_force_figure(
        folder / "fig9_assistance.png",
        grid,
        hand,
        ylabel="assistive force [N]",
        title="Therapist's hand force against the robot's f_T",
    )


def _profile_any(sig: dict[str, F64], grid: F64) -> F64:
    """Unassisted net force against position over the whole travel (released: closing)."""
    alone = sig["assist_phase"] != float(Phase.HELPING)
    x = sig["s_m"][alone]
    f = sig["force_n"][alone]
    order = np.argsort(x, kind="stable")
    out: F64 = np.interp(grid, x[order], f[order], left=np.nan, right=np.nan)
    return out


def _log(
    sink: Sink,
    pop: str,
    assisted: list[dict[str, F64]],
    unassisted: list[dict[str, F64]],
    reproductions: Mapping[str, list[dict[str, F64]]],
) -> None:
    demo_cols = ("s_m", "sd_m_s", "force_n", "hand_force_n", "assist_phase", "patient_force_n")
    for kind, sigs in (("assisted", assisted), ("unassisted", unassisted)):
        for i, sig in enumerate(sigs):
            sink.log_signals(
                f"assist/{pop}/demonstrations/{kind}{i + 1}",
                {c: sig[c] for c in demo_cols},
                time_s=sig["time_s"],
                tick=sig["tick"],
            )
    rep_cols = ("s_m", "sd_m_s", "force_n", "assist_force_n", "patient_force_n")
    for name, sigs in reproductions.items():
        for i, sig in enumerate(sigs):
            sink.log_signals(
                f"assist/{pop}/reproduction/{name}/run{i + 1}",
                {c: sig[c] for c in rep_cols},
                time_s=sig["time_s"],
                tick=sig["tick"],
            )


def _num(value: float | None, digits: int = 2) -> str:
    return "–" if value is None or not math.isfinite(value) else f"{value:.{digits}f}"


def report_markdown(report: dict[str, Any]) -> str:
    """``report.md``: per population, the ablation beside seed 002, and who wins on what."""
    lines = [
        "# Learning the therapist's assistive force (seed 002), like for like",
        "",
        f"Seed {report['seed']}: per therapist population, {report['assisted_demonstrations']} "
        f"assisted and {report['unassisted_demonstrations']} unassisted demonstrations (patient "
        "alone, then the drawer pulled to its full opening and released), six methods learned "
        f"from the same data ({report['n_components']} components each), and "
        f"{report['runs']} reproductions per method with the patient alone (spring ±10 %) and "
        "the robot applying the learned force.",
        "",
        "Metrics (each the mean over the runs):",
        f"- net: {report['comparison']['net']};",
        f"- vs therapist: {report['comparison']['vs_therapist']};",
        f"- ρ helping: {report['comparison']['rho_helping']};",
        f"- shortfall: {report['comparison']['goal_shortfall_mm']}; reached = within "
        f"{report['reach_tolerance_mm']:.0f} mm of x_f at the end.",
        "",
        "Methods: " + "; ".join(f"`{k}` — {v}" for k, v in report["methods"].items()) + ".",
        "",
    ]
    for pop, rows in report["ablation"].items():
        info = report["populations"][pop]
        lines += [
            f"## Population `{pop}`",
            "",
            f"The therapist {info['therapist']}. Goal x_f = {1e3 * info['goal_m']:.1f} mm; "
            f"the patient alone stops at "
            f"{', '.join(f'{1e3 * x:.0f}' for x in info['patient_alone_stops_m'])} mm; the "
            f"therapist's mean hand force peaks at {info['therapist_peak_hand_force_n']:.1f} N "
            f"and they help from {_num(1e3 * info['helping_from_m'], 0)} mm.",
            "",
            "| method | net MAE [N] | net AE_max [N] | net ρ | net ρ helping | "
            "f_T vs therapist MAE [N] | AE_max [N] | ρ | ρ helping | shortfall [mm] | "
            "reached | max f_T [N] |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|",
            f"| seed 002 (paper) | {PAPER['mae_n']} | {PAPER['ae_max_n']} | {PAPER['rho']} | – | "
            "– | – | – | – | – | yes | – |",
        ]
        for r in rows:
            v = r["vs_therapist"]
            lines.append(
                f"| {r['method']} | {_num(r['mae_n'])} | {_num(r['ae_max_n'])} | "
                f"{_num(r['rho'])} | {_num(r['rho_helping'])} | {_num(v['mae_n'])} | "
                f"{_num(v['ae_max_n'])} | {_num(v['rho'])} | {_num(v['rho_helping'])} | "
                f"{_num(r['goal_shortfall_mm'], 1)} | {r['reached_runs']}/{len(r['runs'])} | "
                f"{r['max_assist_force_n']:.1f} |"
            )
        lines += ["", "Which method wins on which metric:", ""]
        for w in info["winners"].values():
            runner = (
                f" (runner-up `{w['runner_up']}`, {_num(w['runner_up_value'])})"
                if w["runner_up"]
                else ""
            )
            lines.append(f"- {w['label']}: **`{w['method']}`**, {_num(w['value'])}{runner}")
        lines += ["", "What the stiffness fits are:", ""]
        for r in rows:
            if "k_therapist_n_m" in r:
                k = r["k_therapist_n_m"]
                lines.append(
                    f"- `{r['method']}`: K_T ≤ 0 in {r['k_therapist_nonpositive']}/{len(k)} "
                    f"components, |K_T| up to {max(abs(x) for x in k):.0f} N/m, |c_T| up to "
                    f"{r['max_abs_offset_n']:.1f} N; the offsets carry "
                    f"{100 * r['offset_share']:.0f} % of |f_T| where the therapist helps."
                )
        lines.append("")
    lines += [
        "## Reading it",
        "",
        "- `affine_spring` is itself an affine spring in x: it favours the offset fits by "
        "construction. `velocity_reaction` is the fairer test.",
        "- The net-force metric includes the patient's and the drawer's forces, the same in "
        "every run: it says less about the assistance than the f_T-vs-therapist metric.",
        "- An offset fit (K_T ≤ 0, force in c_T) is a local affine force model, not a "
        "stiffness; only the total f_T is bounded, never K_T.",
        "- Not like the paper: no sensor noise or stick-slip, impedance (not admittance) "
        "control, a simulated therapist.",
        "",
        "Figures per population: `<population>/figures/fig6_components.png`, "
        "`fig7_assist_force.png`, `fig8_net_force.png` (net force), `fig9_assistance.png` "
        "(the therapist's hand against the robot's f_T).",
        "",
    ]
    return "\n".join(lines)


def summarise(reports: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, dict[str, Any]]]:
    """Over several seeds' reports: per population and method, mean and spread of each metric.

    Returns:
        ``{population: {method: {metric: {"mean", "min", "max"}, "reached": "k/n"}}}``.
    """
    keys = (*_METRICS, "goal_shortfall_mm", *(f"vs_therapist.{m}" for m in _METRICS))
    out: dict[str, dict[str, dict[str, Any]]] = {}
    for pop in POPULATIONS:
        tables = [r["ablation"][pop] for r in reports if pop in r["ablation"]]
        if not tables:
            continue
        out[pop] = {}
        for method in ABLATION:
            rows = [row for t in tables for row in t if row["method"] == method]
            entry: dict[str, Any] = {}
            for key in keys:
                vals = [v for v in (_value(row, key) for row in rows) if math.isfinite(v)]
                entry[key] = (
                    {"mean": float(np.mean(vals)), "min": min(vals), "max": max(vals)}
                    if vals
                    else None
                )
            entry["reached"] = (
                f"{sum(r['reached_runs'] for r in rows)}/{sum(len(r['runs']) for r in rows)}"
            )
            out[pop][method] = entry
    return out
