"""Seed 002: learn the therapist's assistive stiffness; the robot then assists the patient."""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

import numpy as np
from numpy.typing import NDArray

from telerehab.config.slave import SlaveConfig
from telerehab.data import Dataset, EpisodeMeta
from telerehab.errors import ConfigError
from telerehab.experiments import figures
from telerehab.experiments.demonstrations import RMKT_COLUMNS, run_rmkt_trial, session_config
from telerehab.experiments.report_json import write_report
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
)
from telerehab.teleoperator.operators.base import Operator, OperatorView
from telerehab.validation import bounded, check_fields

if TYPE_CHECKING:
    from telerehab.viz import Sink

F64 = NDArray[np.float64]
ASSIST_COLUMNS: Final = (*RMKT_COLUMNS, "assist_phase", "assist_force_n")
"""An assist episode: the RMKT columns, the therapist's phase (0 alone, 1 pushing, 2 released)
and the force the robot itself applied (0 in demonstrations)."""
PAPER: Final = {"mae_n": 1.8763, "ae_max_n": 8.012, "rho": 0.4034}
REACH_TOLERANCE_M: Final = 0.005
_FIT_RATE_HZ: Final = 100.0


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
        assisted: assisted demonstrations (seed 002: 3).
        unassisted: unassisted demonstrations (patient alone, then pulled open and released).
        runs: robot-assisted reproductions, each with the patient's spring varied by ±10 %
            (a patient is not the same every day).
        seed: the experiment's seed.
        assisted_s: length of an assisted demonstration [s].
        unassisted_s: length of an unassisted one [s] (the pull starts at 4 s).
        reproduction_s: length of a reproduction [s].
        therapist: the simulated therapist.
        stiffness: the learning settings (its ``method`` is ignored: both are run).
    """

    assisted: int = bounded(3, ge=1, le=100)
    unassisted: int = bounded(3, ge=1, le=100)
    runs: int = bounded(3, ge=1, le=100)
    seed: int = 0
    assisted_s: float = bounded(12.0, gt=0.0, le=600.0)
    unassisted_s: float = bounded(10.0, gt=0.0, le=600.0)
    reproduction_s: float = bounded(15.0, gt=0.0, le=600.0)
    therapist: AssistParams = field(default_factory=AssistParams)
    stiffness: StiffnessConfig = field(default_factory=StiffnessConfig)

    def __post_init__(self) -> None:
        try:
            check_fields(self)
        except ConfigError as exc:
            raise ConfigError(f"assist: {exc}") from None


@dataclass(frozen=True, eq=False)
class Run:
    """One trial's signals (columns of :data:`ASSIST_COLUMNS`)."""

    kind: str
    index: int
    signals: dict[str, F64]


def _run(
    cfg: SlaveConfig,
    operator: Operator,
    duration_s: float,
    *,
    model: StiffnessModel | None = None,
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

    if dataset is not None and meta is not None:
        with dataset.begin_episode(meta, ASSIST_COLUMNS) as rec:

            def record(row: tuple[float, ...]) -> None:
                rec.append_row(row)
                rows.append(row)

            run_rmkt_trial(
                cfg,
                operator,
                duration_s,
                record,
                assist=assist if model is not None else None,
                extra=extra,
            )
    else:
        run_rmkt_trial(
            cfg,
            operator,
            duration_s,
            rows.append,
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


def net_force_profile(sig: dict[str, F64], grid_m: F64) -> F64:
    """Net force (wrist force + the robot's own assistive force) against position while opening.

    Samples moving in the opening direction faster than 1 mm/s, sorted by position and
    interpolated onto ``grid_m``; NaN outside the positions the run covered.
    """
    moving = sig["sd_m_s"] > 0.001
    x = sig["s_m"][moving]
    f = (sig["force_n"] + sig["assist_force_n"])[moving]
    order = np.argsort(x, kind="stable")
    out = np.interp(grid_m, x[order], f[order], left=np.nan, right=np.nan)
    return out


def force_metrics(reproduced: F64, reference: F64) -> dict[str, float]:
    """MAE, maximum absolute error and Pearson's ρ over the grid points both define."""
    ok = np.isfinite(reproduced) & np.isfinite(reference)
    if ok.sum() < 3:
        return {"mae_n": math.nan, "ae_max_n": math.nan, "rho": math.nan, "points": int(ok.sum())}
    err = np.abs(reproduced[ok] - reference[ok])
    rho = float(np.corrcoef(reproduced[ok], reference[ok])[0, 1])
    return {
        "mae_n": float(err.mean()),
        "ae_max_n": float(err.max()),
        "rho": rho,
        "points": int(ok.sum()),
    }


def run_assist_experiment(
    out: Path,
    cfg: AssistConfig,
    base: SlaveConfig,
    *,
    progress: Callable[[str], None] | None = None,
    sink: Sink | None = None,
) -> dict[str, Any]:
    """Demonstrate, learn both ways, reproduce; write ``report.json``, ``report.md``, figures.

    Returns:
        The report (also in ``out/report.json``; no wall-clock values, so a seed repeats it).
    """
    note = progress or (lambda _m: None)
    slave_cfg = seed002_slave_config(dataclasses.replace(base, seed=cfg.seed))
    for sub in ("models", "reproduction", "figures"):
        (out / sub).mkdir(parents=True, exist_ok=True)
    dataset = Dataset.create(out / "dataset")
    rng = np.random.default_rng([cfg.seed, 2002])
    full = 0.25
    config_json = session_config_json(slave_cfg, cfg)
    assisted: list[dict[str, F64]] = []
    unassisted: list[dict[str, F64]] = []
    for k in range(cfg.assisted):
        op: Operator = AssistingTherapist(cfg.therapist.vary(rng), full, rng, 1e-3)
        meta = EpisodeMeta(
            participant=1,
            modality="rmkt",
            trial=k,
            control_period_s=1e-3,
            seed=cfg.seed,
            link_profile={"link": "none"},
            config={**config_json, "demonstration": "assisted"},
        )
        assisted.append(_run(slave_cfg, op, cfg.assisted_s, dataset=dataset, meta=meta))
        note(f"assisted demonstration {k + 1}")
    for k in range(cfg.unassisted):
        op = PullAndRelease(cfg.therapist.vary(rng), full, rng, 1e-3)
        meta = EpisodeMeta(
            participant=1,
            modality="rmkt",
            trial=cfg.assisted + k,
            control_period_s=1e-3,
            seed=cfg.seed,
            link_profile={"link": "none"},
            config={**config_json, "demonstration": "unassisted"},
        )
        unassisted.append(_run(slave_cfg, op, cfg.unassisted_s, dataset=dataset, meta=meta))
        note(f"unassisted demonstration {k + 1}")
    a_demos = [_demo(s, np.ones(s["s_m"].size, bool)) for s in assisted]
    # Unassisted samples: the patient alone, before the pull and after the release.
    u_demos = [_demo(s, s["assist_phase"] != float(Phase.HELPING)) for s in unassisted]
    patient_scales = np.exp(0.1 * np.clip(rng.standard_normal(cfg.runs), -2.0, 2.0))
    grid = np.linspace(0.02, full - 0.005, 200)
    mean_assisted = np.nanmean([net_force_profile(s, grid) for s in assisted], axis=0)
    results: dict[str, Any] = {}
    models: dict[str, StiffnessModel] = {}
    reproductions: dict[str, list[dict[str, F64]]] = {}
    for method in METHODS:
        scfg = dataclasses.replace(
            cfg.stiffness, method=method, seed=cfg.seed, max_force_n=slave_cfg.safety.max_force_n
        )
        model = fit_stiffness(a_demos, u_demos, scfg, metadata={"seed": cfg.seed})
        path = save_stiffness(out / "models" / f"stiffness_{method}.npz", model)
        model = load_stiffness(path)
        models[method] = model
        runs = []
        rows = []
        for r, scale in enumerate(patient_scales):
            pcfg = dataclasses.replace(
                slave_cfg,
                patient=dataclasses.replace(
                    slave_cfg.patient, stiffness_n_m=slave_cfg.patient.stiffness_n_m * float(scale)
                ),
            )
            sig = _run(pcfg, _Nobody(), cfg.reproduction_s, model=model)
            np.savez(out / "reproduction" / f"{method}_run{r + 1}.npz", **sig)  # type: ignore[arg-type]
            runs.append(sig)
            final = float(sig["s_m"][-1])
            rows.append(
                {
                    "run": r + 1,
                    "patient_stiffness_n_m": float(pcfg.patient.stiffness_n_m),
                    "final_position_m": final,
                    "goal_m": float(model.goal_m[0]),
                    "reached": abs(final - float(model.goal_m[0])) <= REACH_TOLERANCE_M,
                    "max_assist_force_n": float(np.abs(sig["assist_force_n"]).max()),
                    **force_metrics(net_force_profile(sig, grid), mean_assisted),
                }
            )
            note(f"{method} reproduction {r + 1}")
        reproductions[method] = runs
        first = rows[0]
        results[method] = {
            "mae_n": first["mae_n"],
            "ae_max_n": first["ae_max_n"],
            "rho": first["rho"],
            "runs": rows,
            "all_reached": all(x["reached"] for x in rows),
            "max_assist_force_n": max(x["max_assist_force_n"] for x in rows),
            "k_therapist_n_m": model.k_therapist[:, 0].tolist(),
            "c_therapist_n": model.c_therapist[:, 0].tolist(),
            "component_means_m": model.gmm.means[:, 0].tolist(),
            "model": f"models/stiffness_{method}.npz",
        }
    report = {
        "experiment": "assist",
        "seed": cfg.seed,
        "assisted_demonstrations": cfg.assisted,
        "unassisted_demonstrations": cfg.unassisted,
        "n_components": cfg.stiffness.n_components,
        "force_limit_n": slave_cfg.safety.max_force_n,
        "goal_m": float(models["plain"].goal_m[0]),
        "comparison": "net force (wrist + robot assistance) against position while opening, "
        "reproduction run 1 against the mean of the assisted demonstrations",
        "plain": results["plain"],
        "improved": results["affine"],
        "improvement": "affine: per-Gaussian local spring with an offset, F ≈ K (x_f − x) + c, "
        "and the assistance bounded to [0, force limit]",
        "paper": PAPER,
    }
    _figures(out / "figures", models, assisted, unassisted, reproductions, grid, mean_assisted)
    if sink is not None:
        for kind, sigs in (("assisted", assisted), ("unassisted", unassisted)):
            for i, sig in enumerate(sigs):
                sink.log_signals(
                    f"assist/demonstrations/{kind}{i + 1}",
                    {
                        c: sig[c]
                        for c in (
                            "s_m",
                            "sd_m_s",
                            "force_n",
                            "hand_force_n",
                            "assist_phase",
                            "patient_force_n",
                        )
                    },
                    time_s=sig["time_s"],
                    tick=sig["tick"],
                )
        for name, sigs in reproductions.items():
            for i, sig in enumerate(sigs):
                sink.log_signals(
                    f"assist/reproduction/{name}/run{i + 1}",
                    {
                        c: sig[c]
                        for c in ("s_m", "sd_m_s", "force_n", "assist_force_n", "patient_force_n")
                    },
                    time_s=sig["time_s"],
                    tick=sig["tick"],
                )
    return write_report(out, report, report_markdown(report))


def session_config_json(slave_cfg: SlaveConfig, cfg: AssistConfig) -> dict[str, Any]:
    """The slave config and the experiment's settings, as JSON for the episodes."""
    from telerehab.config.master import MasterConfig

    base = session_config(MasterConfig(seed=cfg.seed), slave_cfg)
    base["assist"] = json.loads(json.dumps(dataclasses.asdict(cfg), default=str))
    return base


def _figures(
    folder: Path,
    models: dict[str, StiffnessModel],
    assisted: list[dict[str, F64]],
    unassisted: list[dict[str, F64]],
    reproductions: dict[str, list[dict[str, F64]]],
    grid: F64,
    mean_assisted: F64,
) -> None:
    model = models["plain"]
    xs = [s["s_m"] for s in (*assisted, *unassisted)]
    figures.components_figure(
        folder / "fig6_components.png",
        xs,
        model.gmm.priors,
        model.gmm.means[:, 0],
        model.gmm.covariances[:, 0, 0],
    )
    panels = []
    for method in METHODS:
        sig = reproductions[method][0]
        w = models[method].weights(sig["s_m"][:, None])
        panels.append((method, sig["time_s"], sig["assist_force_n"], w))
    figures.assist_force_figure(folder / "fig7_assist_force.png", panels)
    curves: list[tuple[str, F64, str]] = [
        (
            "unassisted (mean)",
            np.nanmean([_profile_any(s, grid) for s in unassisted], axis=0),
            ":r",
        ),
        ("therapist-assisted (mean)", mean_assisted, "-b"),
    ]
    styles = {"plain": "--g", "affine": "--m"}
    for method in METHODS:
        curves.append(
            (
                f"robot-assisted, {method}",
                net_force_profile(reproductions[method][0], grid),
                styles[method],
            )
        )
    figures.net_force_figure(folder / "fig8_net_force.png", grid, curves)


def _profile_any(sig: dict[str, F64], grid: F64) -> F64:
    """Unassisted net force against position over the whole travel (released: closing)."""
    alone = sig["assist_phase"] != float(Phase.HELPING)
    x = sig["s_m"][alone]
    f = sig["force_n"][alone]
    order = np.argsort(x, kind="stable")
    out: F64 = np.interp(grid, x[order], f[order], left=np.nan, right=np.nan)
    return out


def _num(value: float | None, digits: int = 3) -> str:
    return "–" if value is None or not math.isfinite(value) else f"{value:.{digits}f}"


def report_markdown(report: dict[str, Any]) -> str:
    """``report.md``: our numbers beside seed 002's, per method, and what they show."""
    p, i = report["plain"], report["improved"]
    lines = [
        "# Learning the therapist's assistive stiffness (seed 002)",
        "",
        f"Seed {report['seed']}: {report['assisted_demonstrations']} assisted and "
        f"{report['unassisted_demonstrations']} unassisted demonstrations (patient alone, then "
        f"the drawer pulled to its full opening and released), a GMM of "
        f"{report['n_components']} components over the grip position, per-Gaussian WLS "
        "stiffness, and the patient alone with the robot applying the learned force.",
        "",
        f"Compared: {report['comparison']}.",
        "",
        "| | MAE [N] | AE_max [N] | ρ | reached the goal (all runs) | max assist force [N] |",
        "|---|---|---|---|---|---|",
        f"| seed 002 (paper) | {PAPER['mae_n']} | {PAPER['ae_max_n']} | {PAPER['rho']} | yes | – |",
        f"| plain (eq. 4–6) | {_num(p['mae_n'])} | {_num(p['ae_max_n'])} | {_num(p['rho'])} | "
        f"{'yes' if p['all_reached'] else 'no'} | {p['max_assist_force_n']:.1f} |",
        f"| improved (affine) | {_num(i['mae_n'])} | {_num(i['ae_max_n'])} | {_num(i['rho'])} | "
        f"{'yes' if i['all_reached'] else 'no'} | {i['max_assist_force_n']:.1f} |",
        "",
        f"Goal x_f = {1e3 * report['goal_m']:.1f} mm; the force limit is "
        f"{report['force_limit_n']:.0f} N. Reached = within 5 mm of x_f at the end.",
        "",
        "## Reproductions (patient spring varied ±10 %)",
        "",
        "| method | run | patient [N/m] | final [mm] | reached | MAE [N] | AE_max [N] | ρ |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, res in (("plain", p), ("improved", i)):
        for r in res["runs"]:
            lines.append(
                f"| {name} | {r['run']} | {r['patient_stiffness_n_m']:.1f} | "
                f"{1e3 * r['final_position_m']:.1f} | {'yes' if r['reached'] else 'no'} | "
                f"{_num(r['mae_n'])} | {_num(r['ae_max_n'])} | {_num(r['rho'])} |"
            )
    kmax = max(p["k_therapist_n_m"], key=abs)
    lines += [
        "",
        "## What it shows",
        "",
        f"- The plain method's largest |K_T| is {kmax:.0f} N/m: the component that has to "
        "explain the force near the goal with a short lever arm x_f − x (the paper's k = 11 "
        "problem). Applied over its whole region it distorts the force there.",
        "- The affine fit gives every component its own offset, so a force that does not vanish "
        "at the goal costs an offset, not a huge stiffness; the assistance is bounded to "
        "[0, force limit] (a therapist helps, never resists).",
        "- Our numbers differ from the paper's because the simulated task has no sensor noise "
        "or stick-slip, the robot is under impedance (not admittance) control, and the "
        "comparison is on a position grid of the opening motion.",
        "",
        "Figures: `figures/fig6_components.png`, `figures/fig7_assist_force.png`, "
        "`figures/fig8_net_force.png`.",
        "",
    ]
    return "\n".join(lines)
