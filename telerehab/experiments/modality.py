"""The RMKT-vs-TMKT experiment of seed 003: demonstrations, skills, imitation, report.

Over 600 lines: the single-seed run, the multi-seed run and their reports share this
module's config, cell type and paper constants in both directions; the split into plan, run
and report modules (as the delay sweep has) is left for the next change to this experiment.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from contextlib import AbstractContextManager, nullcontext
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

import numpy as np
from scipy import stats

from telerehab.config.master import MasterConfig
from telerehab.config.slave import SlaveConfig
from telerehab.data import Dataset, EpisodeInfo
from telerehab.errors import ConfigError
from telerehab.experiments import figures, modality_stats
from telerehab.experiments.demonstrations import (
    MODALITIES,
    Modality,
    SessionPlan,
    record_session,
)
from telerehab.experiments.imitation import ImitationResult, run_imitation
from telerehab.experiments.parallel import run_units
from telerehab.experiments.report_json import write_report
from telerehab.experiments.ripple import velocity_ripple_m_s
from telerehab.learning.skill import (
    Demonstration,
    LearnConfig,
    Skill,
    demonstration_from_arrays,
    learn_skill,
    save_skill,
)
from telerehab.teleoperator.build import build_therapist
from telerehab.validation import bounded, check_fields

if TYPE_CHECKING:
    from telerehab.viz import Sink

_LOG = logging.getLogger(__name__)

PAPER_TABLE: Final = {
    # seed 003 Fig. 7c: mean, max, min GMR output variance per participant and modality (the
    # paper labels them mm/s; they are variances of a velocity in mm/s, i.e. (mm/s)²).
    (1, "rmkt"): (273.4, 781.1, 56.3),
    (1, "tmkt"): (223.1, 530.5, 62.2),
    (2, "rmkt"): (151.5, 714.6, 75.2),
    (2, "tmkt"): (686.8, 1468.8, 215.1),
    (3, "rmkt"): (170.5, 760.3, 44.0),
    (3, "tmkt"): (596.8, 1444.2, 63.8),
    (4, "rmkt"): (258.9, 660.3, 72.8),
    (4, "tmkt"): (489.1, 1281.6, 166.2),
}
PAPER_P_VALUE: Final = 0.0348
PAPER_MEANS: Final = {"rmkt": 213.6, "tmkt": 498.9}
"""seed 003: the mean over participants of the mean variance per modality [(mm/s)²]."""
PAPER_RATIO: Final = PAPER_MEANS["tmkt"] / PAPER_MEANS["rmkt"]  # 498.9 / 213.6 = 2.34
ARRIVAL_M: Final = 0.001
"""The imitation's motion ends at its first arrival within this of the goal [m]."""
MAX_SEEDS: Final = 1000
_MM2: Final = 1e6  # (m/s)² → (mm/s)²


@dataclass(frozen=True, slots=True)
class ModalityConfig:
    """What the modality experiment runs.

    Attributes:
        participants: number of simulated participants (numbered 1 … N).
        trials: demonstrations per participant and modality (seed 003: 5).
        seed: the experiment's seed (participants, references, noise, links, fits).
        trial_duration_s: length of each demonstration [s].
        imitation_duration_s: length of each imitation run [s].
        learn: how the skills are learned.
    """

    participants: int = bounded(4, ge=1, le=100)
    trials: int = bounded(5, ge=1, le=100)
    seed: int = 0
    trial_duration_s: float = bounded(10.0, ge=1.0, le=600.0)
    imitation_duration_s: float = bounded(12.0, ge=2.0, le=600.0)
    learn: LearnConfig = field(default_factory=LearnConfig)

    def __post_init__(self) -> None:
        check_fields(self)

    def plan(self) -> SessionPlan:
        """The demonstration session: participants 1 … N, both modalities."""
        return SessionPlan(
            participants=tuple(range(1, self.participants + 1)),
            trials=self.trials,
            modalities=MODALITIES,
            trial_duration_s=self.trial_duration_s,
        )


@dataclass(frozen=True, eq=False)
class CellResult:
    """One participant × modality: the demonstrations, the skill, the imitation."""

    participant: int
    modality: Modality
    demos: list[Demonstration]
    skill: Skill
    imitation: ImitationResult
    model_path: Path
    ripple_m_s: float = math.nan
    """The mean over the cell's demonstrations of the slave velocity's ripple (1 kHz)."""


Progress = Callable[[str], None]


def demonstrations_of(
    dataset: Dataset, infos: Sequence[EpisodeInfo], cfg: LearnConfig
) -> list[Demonstration]:
    """The slave's position and velocity of each episode, prepared for learning."""
    demos = []
    for info in infos:
        ep = dataset.load(info.episode_id)
        demos.append(
            demonstration_from_arrays(
                ep.column("time_s"),
                ep.column("s_m"),
                ep.column("sd_m_s"),
                cfg,
                source=str(dataset.episode_dir(info.episode_id)),
            )
        )
    return demos


def run_modality_experiment(
    out: Path,
    cfg: ModalityConfig,
    master_cfg: MasterConfig,
    slave_cfg: SlaveConfig,
    *,
    progress: Progress | None = None,
    sink: Sink | None = None,
    jobs: int = 1,
) -> dict[str, Any]:
    """Run the whole experiment into ``out`` and return ``report.json``'s content.

    ``out`` gets ``dataset/`` (every demonstration), ``models/`` (one skill per participant
    and modality), ``imitation/`` (each run's signals), ``figures/``, ``report.json`` and
    ``report.md``. Everything is seeded: the same config gives the same ``report.json``.

    Args:
        out: the run folder (created; must not hold a dataset already).
        cfg: participants, trials, durations, learning settings, seed.
        master_cfg: the master/therapist config (its seed is replaced by ``cfg.seed``).
        slave_cfg: the slave config.
        progress: called after each step with a short description.
        sink: where to log the recording (None: no recording).
        jobs: demonstrations, then participant × modality cells, run at once in worker
            processes; the report is the same for any value.

    Returns:
        The report (also written to ``report.json``).

    Raises:
        ConfigError: ``jobs`` is not a whole number ≥ 1.
    """
    import dataclasses

    master_cfg = dataclasses.replace(master_cfg, seed=cfg.seed)
    slave_cfg = dataclasses.replace(slave_cfg, seed=cfg.seed)
    out.mkdir(parents=True, exist_ok=True)
    for sub in ("models", "imitation", "figures"):
        (out / sub).mkdir(exist_ok=True)
    dataset = Dataset.create(out / "dataset")
    note = progress or (lambda _msg: None)
    infos = record_session(
        dataset, master_cfg, slave_cfg, cfg.plan(), progress=note, jobs=jobs
    )
    if sink is not None:
        _log_demonstrations(sink, dataset, infos)
    units = [
        _CellUnit(
            out, dataset.root, cfg, slave_cfg, participant, modality,
            tuple(
                i for i in infos
                if i.meta.participant == participant and i.meta.modality == modality
            ),
        )
        for participant in range(1, cfg.participants + 1)
        for modality in MODALITIES
    ]

    def cell_done(_index: int, cell: CellResult) -> None:
        label = f"P{cell.participant} {cell.modality.upper()}"
        note(f"{label} learned (K = {cell.skill.state_model.n_components})")
        note(f"{label} imitated")

    cells = run_units(_learn_and_imitate_cell, units, jobs, cell_done)
    if sink is not None:
        for cell in cells:
            _log_cell(sink, cell)
    report = build_report(cfg, cells)
    _write_figures(out / "figures", cfg, master_cfg, cells)
    return write_report(out, report, report_markdown(report))


def parse_seeds(text: str) -> tuple[int, ...]:
    """Seeds from ``0-9``, ``0,3,7`` or a mix (``0-4,8``), in the order given.

    Raises:
        ConfigError: not whole numbers ≥ 0, a range running down, a seed twice, or more than
            :data:`MAX_SEEDS` seeds.
    """
    seeds: list[int] = []
    for part in (p.strip() for p in text.split(",")):
        lo_text, dash, hi_text = part.partition("-")
        try:
            lo = int(lo_text)
            hi = int(hi_text) if dash else lo
        except ValueError:
            raise ConfigError(
                f"--seeds = {text!r}: expected whole numbers >= 0 as 0-9 or 0,3,7"
            ) from None
        if lo < 0 or hi < lo:
            raise ConfigError(f"--seeds = {text!r}: {part!r} is not a range of seeds >= 0")
        if hi - lo + 1 + len(seeds) > MAX_SEEDS:
            raise ConfigError(f"--seeds = {text!r}: more than {MAX_SEEDS} seeds")
        seeds += range(lo, hi + 1)
    if len(set(seeds)) != len(seeds):
        raise ConfigError(f"--seeds = {text!r}: a seed is named twice")
    return tuple(seeds)


def seed_folder(seed: int) -> str:
    """The run folder of one seed inside a several-seed run (``seed007``)."""
    return f"seed{seed:03d}"


def run_modality_seeds(
    out: Path,
    cfg: ModalityConfig,
    seeds: Sequence[int],
    master_cfg: MasterConfig,
    slave_cfg: SlaveConfig,
    *,
    progress: Progress | None = None,
    sink_for: Callable[[int], AbstractContextManager[Sink | None]] | None = None,
    jobs: int = 1,
) -> dict[str, Any]:
    """The experiment once per seed, then the statistics over seeds in ``out/report.json``.

    Seed S runs as :func:`run_modality_experiment` with ``cfg.seed`` and ``cfg.learn.seed``
    set to S, into ``out/seedSSS/`` (its ``report.json`` is the one ``--seed S`` writes);
    ``out`` gets the summary (:func:`build_seeds_report`), ``report.md`` and
    ``figures/effect_over_seeds.png``.

    Args:
        out: the run folder.
        cfg: participants, trials, durations, learning settings (their seeds are replaced).
        seeds: the seeds, at least one.
        master_cfg: the master/therapist config.
        slave_cfg: the slave config.
        progress: as for :func:`run_modality_experiment`.
        sink_for: a context manager giving the recording sink of a seed (None: no recording).
        jobs: worker processes within each seed's run.

    Returns:
        The summary report (also written to ``report.json``).

    Raises:
        ConfigError: no seed, or a seed twice.
    """
    import dataclasses

    if not seeds or len(set(seeds)) != len(seeds):
        raise ConfigError(f"seeds = {list(seeds)}: must name at least one seed, each once")
    out.mkdir(parents=True, exist_ok=True)
    reports = []
    for seed in seeds:
        seed_cfg = dataclasses.replace(
            cfg, seed=seed, learn=dataclasses.replace(cfg.learn, seed=seed)
        )
        with sink_for(seed) if sink_for is not None else nullcontext() as sink:
            reports.append(
                run_modality_experiment(
                    out / seed_folder(seed), seed_cfg, master_cfg, slave_cfg,
                    progress=progress, sink=sink, jobs=jobs,
                )
            )
    summary = build_seeds_report(reports)
    (out / "figures").mkdir(exist_ok=True)
    eff = summary["effect"]
    figures.seed_effect_figure(
        out / "figures" / "effect_over_seeds.png", list(seeds), eff["ratios"],
        eff["ratio_ci95"], PAPER_RATIO, eff["p_values"],
    )
    return write_report(out, summary, seeds_markdown(summary))


@dataclass(frozen=True, slots=True)
class _CellUnit:
    """One participant × modality: what its worker needs to learn and imitate (picklable)."""

    out: Path
    dataset_root: Path
    cfg: ModalityConfig
    slave_cfg: SlaveConfig
    participant: int
    modality: Modality
    infos: tuple[EpisodeInfo, ...]


def _learn_and_imitate_cell(unit: _CellUnit) -> CellResult:
    """Learn the cell's skill from its demonstrations, save it, drive the slave with it."""
    cfg, participant, modality = unit.cfg, unit.participant, unit.modality
    dataset = Dataset.open(unit.dataset_root, recover=False)
    mine = list(unit.infos)
    demos = demonstrations_of(dataset, mine, cfg.learn)
    ripple = float(np.mean([_ripple(dataset, info) for info in mine]))
    skill = learn_skill(
        demos,
        cfg.learn,
        metadata={
            "participant": participant,
            "modality": modality,
            "seed": cfg.seed,
            "dataset": "dataset",
            "episodes": [i.episode_id for i in mine],
        },
    )
    model_path = save_skill(unit.out / "models" / f"p{participant}_{modality}.npz", skill)
    result = run_imitation(unit.slave_cfg, skill, cfg.imitation_duration_s)
    result.table.save_npz(
        unit.out / "imitation" / f"p{participant}_{modality}.npz",
        {
            "participant": participant,
            "modality": modality,
            "model": model_path.name,
            **result.summary(),
        },
    )
    return CellResult(participant, modality, demos, skill, result, model_path, ripple)


def _ripple(dataset: Dataset, info: EpisodeInfo) -> float:
    """The ripple of one recorded demonstration's slave velocity [m/s]."""
    ep = dataset.load(info.episode_id)
    dt = float(np.median(np.diff(ep.column("time_s"))))
    return velocity_ripple_m_s(ep.column("sd_m_s"), dt)


def _log_demonstrations(sink: Sink, dataset: Dataset, infos: list[EpisodeInfo]) -> None:
    for info in infos:
        ep = dataset.load(info.episode_id)
        m = info.meta
        sink.log_signals(
            f"demonstrations/p{m.participant}/{m.modality}/trial{m.trial + 1}",
            {
                c: ep.column(c)
                for c in (
                    "s_m",
                    "sd_m_s",
                    "force_n",
                    "drawer_m",
                    "hand_force_n",
                    "reference_m",
                    "patient_force_n",
                )
            },
            time_s=ep.column("time_s"),
            tick=ep.column("tick"),
        )


def _log_cell(sink: Sink, cell: CellResult) -> None:
    base = f"learning/p{cell.participant}/{cell.modality}"
    sink.log_demonstrations(
        f"{base}/demonstrations", [(d.position_m, d.velocity_m_s) for d in cell.demos]
    )
    model = cell.skill.state_model
    sink.log_gmm(f"{base}/gmm", model.means, model.covariances)
    x, mean, var = _gmr_curve(cell)
    sink.log_gmr_band(f"{base}/gmr", x, mean, var)
    table = cell.imitation.table
    sink.log_signals(
        f"imitation/p{cell.participant}/{cell.modality}",
        {
            c: table.column(c)
            for c in (
                "s_m",
                "sd_m_s",
                "cmd_velocity_m_s",
                "gmr_variance_m2_s2",
                "force_n",
                "end_stop_force_n",
            )
        },
        time_s=table.column("time_s"),
        tick=table.column("tick"),
    )
    sink.log_demonstrations(f"{base}/imitation", [(table.column("s_m"), table.column("sd_m_s"))])


def _gmr_curve(cell: CellResult) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    lo = min(float(d.position_m.min()) for d in cell.demos)
    hi = max(float(d.position_m.max()) for d in cell.demos)
    x = np.linspace(lo, hi, 200)
    mean, cov = cell.skill.gmr.predict(x[:, None])
    return x, mean[:, 0], cov[:, 0, 0]


def _finite(value: float) -> float | None:
    return value if math.isfinite(value) else None


def build_report(cfg: ModalityConfig, cells: list[CellResult]) -> dict[str, Any]:
    """``report.json``: the Fig. 7c table, the t-test, the imitation outcomes (no wall times)."""
    table = [
        {
            "participant": c.participant,
            "modality": c.modality,
            "var_mean": c.imitation.var_mean_m2_s2 * _MM2,
            "var_max": c.imitation.var_max_m2_s2 * _MM2,
            "var_min": c.imitation.var_min_m2_s2 * _MM2,
        }
        for c in cells
    ]
    means: dict[str, list[float]] = {
        m: [float(r["var_mean"]) for r in table if r["modality"] == m] for m in MODALITIES
    }
    t_test: dict[str, Any] = {
        "variant": "Student's two-sample t-test, equal variances (scipy.stats.ttest_ind)",
        "samples": "per-participant mean GMR variance, RMKT against TMKT",
        "statistic": None,
        "p_value": None,
    }
    if cfg.participants >= 2:
        res = stats.ttest_ind(means["rmkt"], means["tmkt"], equal_var=True)
        paired = stats.ttest_rel(means["rmkt"], means["tmkt"])
        t_test.update(
            statistic=_finite(float(res.statistic)),
            p_value=_finite(float(res.pvalue)),
            df=float(res.df),
            paired_statistic=_finite(float(paired.statistic)),
            paired_p_value=_finite(float(paired.pvalue)),
        )
    imitation = [
        {
            "participant": c.participant,
            "modality": c.modality,
            "final_position_m": c.imitation.final_position_m,
            "goal_m": c.imitation.goal_m,
            "overshoot_m": c.imitation.overshoot_m,
            "reached": c.imitation.reached,
            "rest_speed_m_s": c.imitation.rest_speed_m_s,
            "end_stop_force_n": c.imitation.end_stop_force_n,
            "peak_force_n": c.imitation.peak_force_n,
            "settle_time_s": _finite(c.imitation.settle_time_s),
            "out_of_distribution_ticks": c.imitation.out_of_distribution_ticks,
            "n_components": c.skill.state_model.n_components,
            "model": f"models/{c.model_path.name}",
        }
        for c in cells
    ]
    spread = [cell_spread(c) for c in cells]
    return {
        "experiment": "modality",
        "seed": cfg.seed,
        "participants": cfg.participants,
        "trials": cfg.trials,
        "table_unit": "(mm/s)^2",
        "table": table,
        "t_test": t_test,
        "effect": seed_effect(means["rmkt"], means["tmkt"], t_test["p_value"]),
        "demonstrations": spread,
        "modalities": {m: modality_summary(spread, m) for m in MODALITIES},
        "imitation": imitation,
        "all_reached": all(r["reached"] for r in imitation),
    }


def seed_effect(
    rmkt: Sequence[float], tmkt: Sequence[float], p_value: float | None
) -> dict[str, Any]:
    """One seed's effect: the ratio of the mean variances, Hedges' g and the t-test's p.

    Args:
        rmkt: per participant, the mean GMR variance in RMKT [(mm/s)²].
        tmkt: the same in TMKT, participants in the same order.
        p_value: the t-test's p on the same samples (None with one participant).
    """
    many = len(rmkt) >= 2 and len(tmkt) >= 2
    return {
        "ratio": float(np.mean(tmkt)) / float(np.mean(rmkt)),  # TMKT / RMKT of the means
        "hedges_g": modality_stats.hedges_g(rmkt, tmkt) if many else None,
        "p_value": p_value,
        "paper_ratio": PAPER_RATIO,
    }


def cell_spread(cell: CellResult) -> dict[str, Any]:
    """One participant × modality: ripple, between/within-trial variance, imitation RMSE.

    The variances are of the training demonstrations' velocity (rest cut, 100 Hz) on
    :data:`~telerehab.experiments.modality_stats.DEFAULT_BINS` position bins over the range
    every demonstration covers; the RMSE compares the imitation's measured velocity, from its
    start to its first arrival within 1 mm of the goal, with the demonstrations' mean on the
    same bins.
    """
    xs = [d.position_m for d in cell.demos]
    vs = [d.velocity_m_s for d in cell.demos]
    edges = modality_stats.bin_edges(xs)
    between, within = modality_stats.between_within_variance(xs, vs, edges)
    table = cell.imitation.table
    x, v = table.column("s_m"), table.column("sd_m_s")
    near = np.flatnonzero(np.abs(x - cell.imitation.goal_m) <= ARRIVAL_M)
    end = int(near[0]) + 1 if near.size else x.size
    rmse = modality_stats.imitation_velocity_rmse(xs, vs, x[:end], v[:end], edges)
    return {
        "participant": cell.participant,
        "modality": cell.modality,
        "ripple_mm_s": 1e3 * cell.ripple_m_s,
        "between_trial_var": between * _MM2,
        "within_trial_var": within * _MM2,
        "imitation_velocity_rmse_mm_s": 1e3 * rmse,
    }


SPREAD_KEYS: Final = (
    "ripple_mm_s",
    "between_trial_var",
    "within_trial_var",
    "imitation_velocity_rmse_mm_s",
)


def modality_summary(rows: Sequence[dict[str, Any]], modality: str) -> dict[str, float | None]:
    """The mean over participants of each of :data:`SPREAD_KEYS` (None: no finite value)."""
    out: dict[str, float | None] = {}
    for key in SPREAD_KEYS:
        vals = [
            r[key] for r in rows
            if r["modality"] == modality and r[key] is not None and math.isfinite(r[key])
        ]
        out[key] = float(np.mean(vals)) if vals else None
    return out


def _write_figures(
    folder: Path, cfg: ModalityConfig, master_cfg: MasterConfig, cells: list[CellResult]
) -> None:
    for modality in MODALITIES:
        panels = []
        tpanels = []
        for c in (c for c in cells if c.modality == modality):
            reference = build_therapist(master_cfg, participant=c.participant).reference
            grid = np.arange(0.0, reference.end_s, 0.01)
            rx, rv = reference.sample(grid)
            table = c.imitation.table
            panels.append(
                figures.PhasePlot(
                    title=f"Participant {c.participant}",
                    demos=[(d.position_m, d.velocity_m_s) for d in c.demos],
                    imitation=(table.column("s_m"), table.column("sd_m_s")),
                    reference=(rx, rv),
                    gmr=_gmr_curve(c),
                )
            )
            t_end = max(float(d.time_s[-1]) for d in c.demos)
            tq = np.linspace(0.0, t_end, 200)
            tm, tc = c.skill.time_gmr.predict(tq[:, None])
            tpanels.append(
                (
                    f"Participant {c.participant}",
                    [(d.time_s, d.position_m) for d in c.demos],
                    (tq, tm[:, 0], tc[:, 0, 0]),
                )
            )
        figures.phase_figure(
            folder / f"fig7_{modality}.png",
            panels,
            f"{modality.upper()}: demonstrations, GMR and imitation",
        )
        figures.time_figure(
            folder / f"time_gmr_{modality}.png",
            tpanels,
            f"{modality.upper()}: time-based GMM/GMR (seed 000)",
        )
    groups = {
        m.upper(): [c.imitation.var_mean_m2_s2 * _MM2 for c in cells if c.modality == m]
        for m in MODALITIES
    }
    figures.box_figure(
        folder / "fig8_boxplot.png",
        groups,
        "mean GMR variance [(mm/s)²]",
        "Average GMR variance per participant",
    )


def _fmt(value: float | None, digits: int = 1) -> str:
    return "–" if value is None or not math.isfinite(value) else f"{value:.{digits}f}"


def _direction_sentence(mean_r: float, mean_t: float, p_value: float | None) -> str:
    more = "TMKT" if mean_t > mean_r else "RMKT"
    ratio = max(mean_t, mean_r) / max(min(mean_t, mean_r), 1e-12)
    if p_value is None:
        return (
            f"Here {more} demonstrations vary more ({ratio:.1f}×); no t-test with one participant."
        )
    verdict = "significant" if p_value < 0.05 else "not significant"
    return (
        f"Here {more} demonstrations vary more ({ratio:.1f}× the other's mean variance); the "
        f"difference is {verdict} at the 5 % level (p = {p_value:.4f})."
    )


def report_markdown(report: dict[str, Any]) -> str:
    """``report.md``: the tables with the paper's numbers beside ours, and what they show."""
    lines = [
        "# RMKT vs TMKT (seed 003, sections VI–VII)",
        "",
        f"Seed {report['seed']}, {report['participants']} simulated participants × "
        f"{report['trials']} demonstrations per modality; one skill (state-based GMM/GMR with "
        "the goal-stable policy) per participant and modality; one imitation run each.",
        "",
        "## GMR output variance during imitation (Fig. 7c)",
        "",
        "Variance of the GMR velocity along each imitation run (from the start to the first "
        "arrival within 1 mm of the goal), in (mm/s)². The paper labels its values mm/s; they "
        "are variances of a velocity in mm/s.",
        "",
        "| participant | modality | mean | max | min | paper mean | paper max | paper min |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for row in report["table"]:
        paper = PAPER_TABLE.get((row["participant"], row["modality"]))
        pm = [_fmt(v) for v in paper] if paper else ["–"] * 3
        lines.append(
            f"| {row['participant']} | {row['modality'].upper()} | {row['var_mean']:.1f} | "
            f"{row['var_max']:.1f} | {row['var_min']:.1f} | {' | '.join(pm)} |"
        )
    tt = report["t_test"]
    lines += [
        "",
        "## Student's t-test between the modalities (Fig. 8)",
        "",
        f"{tt['variant']} on the {tt['samples']}: t = {_fmt(tt['statistic'], 3)}, "
        f"p = {_fmt(tt['p_value'], 4)} (paper: p = {PAPER_P_VALUE}). "
        f"Paired (same participants) for reference: t = {_fmt(tt.get('paired_statistic'), 3)}, "
        f"p = {_fmt(tt.get('paired_p_value'), 4)}.",
        "",
        "Why this variant: the paper names Student's t-test on the average variances; applied to "
        "its own Fig. 7c means, the equal-variance two-sample test gives p = 0.0348 exactly (the "
        "paired test gives 0.113 and Welch's 0.060), so this is the one it used.",
        "",
        f"Effect: TMKT / RMKT ratio of the mean variances {report['effect']['ratio']:.2f} "
        f"(paper 498.9 / 213.6 = {PAPER_RATIO:.2f}), Hedges' g "
        f"{_fmt(report['effect']['hedges_g'], 2)}. One seed says little: "
        "`--seeds 0-9` gives the spread over seeds.",
        "",
        "## Spread of the demonstrations, quality of the imitation",
        "",
        f"Ripple: {RIPPLE_METHOD}. Variances: {SPREAD_METHOD}. RMSE: {RMSE_METHOD}.",
        "",
        "| participant | modality | ripple [mm/s] | between-trial var | within-trial var "
        "| imitation velocity RMSE [mm/s] |",
        "|---|---|---|---|---|---|",
        *(
            f"| {r['participant']} | {r['modality'].upper()} | {_fmt(r['ripple_mm_s'], 2)} | "
            f"{_fmt(r['between_trial_var'])} | {_fmt(r['within_trial_var'])} | "
            f"{_fmt(r['imitation_velocity_rmse_mm_s'], 2)} |"
            for r in report["demonstrations"]
        ),
        "",
        "## Imitation: the slave alone, patient spring on",
        "",
        "Reached = within 5 mm of the demonstrated mean final position, never past it by more "
        "than 5 mm, slower than 1 mm/s over the last second, end stop pressed with at most 5 N.",
        "",
        "| participant | modality | goal [mm] | final [mm] | overshoot [mm] | rest speed [mm/s] "
        "| end stop [N] | settle [s] | reached |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in report["imitation"]:
        lines.append(
            f"| {r['participant']} | {r['modality'].upper()} | {1e3 * r['goal_m']:.1f} | "
            f"{1e3 * r['final_position_m']:.1f} | {1e3 * r['overshoot_m']:.2f} | "
            f"{1e3 * r['rest_speed_m_s']:.3f} | {r['end_stop_force_n']:.2f} | "
            f"{_fmt(r['settle_time_s'], 2)} | {'yes' if r['reached'] else 'NO'} |"
        )
    ours = {m: [r["var_mean"] for r in report["table"] if r["modality"] == m] for m in MODALITIES}
    mean_r = float(np.mean(ours["rmkt"]))
    mean_t = float(np.mean(ours["tmkt"]))
    lines += [
        "",
        "## Against the paper",
        "",
        f"- Mean over participants of the mean variance: RMKT {mean_r:.1f}, TMKT {mean_t:.1f} "
        "(mm/s)²; paper RMKT 213.6, TMKT 498.9.",
        "- Our variances are lower than the paper's: the simulated therapists are steadier than "
        "people (their trial-to-trial variation is a few per cent of their parameters), the "
        "simulated drawer has no stick-slip, and the GMR here uses the full conditional "
        "covariance of the mixture on demonstrations cut to the motion.",
        f"- {_direction_sentence(mean_r, mean_t, tt['p_value'])} The paper found TMKT less "
        "consistent for three of its four participants (p = 0.0348). In the simulation the "
        "same participant gives both modalities; only the path differs: the master's inertia, "
        "the force filter, the slave's velocity tracking and the display through the link. "
        "The paper's participants also lacked co-location, which the simulation does not model.",
        "- The imitation ends at the demonstrated goal by construction (the stable blend of "
        "`telerehab.learning.stable_velocity_policy`); the paper's plain GMR has no attractor.",
        "",
        "Figures: `figures/fig7_rmkt.png`, `figures/fig7_tmkt.png` (velocity–position), "
        "`figures/fig8_boxplot.png`, `figures/time_gmr_*.png` (time-based GMR).",
        "",
    ]
    return "\n".join(lines)


RATIO_CI_METHOD: Final = (
    "Student t-interval of the mean over seeds of the per-seed ratio: "
    "mean ± t(0.975, n-1) · s / sqrt(n), s with ddof = 1"
)
BOOTSTRAP_METHOD: Final = (
    f"percentile bootstrap of the mean over seeds, {modality_stats.BOOTSTRAP_RESAMPLES} "
    f"resamples, numpy default_rng({modality_stats.BOOTSTRAP_SEED})"
)
SPREAD_METHOD: Final = (
    f"training demonstrations (rest cut, 100 Hz) on {modality_stats.DEFAULT_BINS} equal "
    "position bins over the range every demonstration of the participant and modality "
    "covers, bins with >= 2 samples of every trial: between_trial_var = mean over bins of the "
    "variance (ddof 1) over trials of the trial's bin-mean velocity; within_trial_var = mean "
    "over bins and trials of the velocity's variance (ddof 0) inside the bin; (mm/s)^2"
)
RMSE_METHOD: Final = (
    "sqrt(mean over bins of (imitation's bin-mean velocity - mean over demonstrations of their "
    "bin-mean velocity)^2), the same bins, the imitation's measured velocity from its start to "
    "its first arrival within 1 mm of the goal; mm/s"
)
RIPPLE_METHOD: Final = (
    "std of the slave velocity (1 kHz) about its centred 50 ms moving average over the moving "
    "part (smoothed speed >= 5 mm/s), mean over the demonstrations; mm/s"
)


def _mean_or_none(values: Sequence[float | None]) -> float | None:
    finite = [v for v in values if v is not None and math.isfinite(v)]
    return float(np.mean(finite)) if finite else None


def build_seeds_report(reports: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """``report.json`` of a several-seed run from the seeds' own reports (as written).

    ``effect``: the per-seed ratio of the mean variances (TMKT / RMKT), their mean and 95 %
    interval (t and bootstrap), Hedges' g and the t-test's p per seed, the share of seeds with
    p < 0.05, the paper's ratio beside them. ``modalities``: per modality the mean over seeds
    of the mean over participants of the mean GMR variance and of each of
    :data:`SPREAD_KEYS`, with the per-seed values.

    Raises:
        ConfigError: no report.
    """
    if not reports:
        raise ConfigError("no seed reports to summarise")
    seeds = [int(r["seed"]) for r in reports]
    ratios = [float(r["effect"]["ratio"]) for r in reports]
    p_values = [r["effect"]["p_value"] for r in reports]
    many = len(ratios) >= 2
    effect = {
        "ratios": ratios,
        "ratio_mean": float(np.mean(ratios)),  # mean over seeds of mean_T / mean_R
        "ratio_ci95": list(modality_stats.t_interval(ratios)) if many else None,
        "ratio_ci95_method": RATIO_CI_METHOD,
        "ratio_ci95_bootstrap": list(modality_stats.bootstrap_interval(ratios))
        if many else None,
        "ratio_ci95_bootstrap_method": BOOTSTRAP_METHOD,
        "hedges_g": [r["effect"]["hedges_g"] for r in reports],
        "hedges_g_mean": _mean_or_none([r["effect"]["hedges_g"] for r in reports]),
        "hedges_g_method": "per seed, TMKT against RMKT on the per-participant mean GMR "
        "variances: (mean_T - mean_R) / pooled SD (ddof 1), times the exact small-sample "
        "correction Γ(df/2) / (sqrt(df/2) Γ((df-1)/2))",
        "p_values": p_values,
        "p_value_test": reports[0]["t_test"]["variant"],
        "share_p_below_0_05": modality_stats.share_below(p_values),
        "paper_ratio": PAPER_RATIO,
        "paper_ratio_of": f"{PAPER_MEANS['tmkt']} / {PAPER_MEANS['rmkt']}",
        "paper_p_value": PAPER_P_VALUE,
    }
    modalities: dict[str, Any] = {}
    for m in MODALITIES:
        per_seed: dict[str, list[float | None]] = {
            "var_mean": [
                float(np.mean([row["var_mean"] for row in r["table"] if row["modality"] == m]))
                for r in reports
            ],
            **{key: [r["modalities"][m][key] for r in reports] for key in SPREAD_KEYS},
        }
        modalities[m] = {
            **{key: _mean_or_none(vals) for key, vals in per_seed.items()},
            "paper_var_mean": PAPER_MEANS[m],
            "per_seed": per_seed,
        }
    return {
        "experiment": "modality",
        "seeds": seeds,
        "participants": reports[0]["participants"],
        "trials": reports[0]["trials"],
        "runs": [f"{seed_folder(s)}/report.json" for s in seeds],
        "table_unit": "(mm/s)^2",
        "effect": effect,
        "modalities": modalities,
        "methods": {
            "between_within_var": SPREAD_METHOD,
            "imitation_velocity_rmse_mm_s": RMSE_METHOD,
            "ripple_mm_s": RIPPLE_METHOD,
        },
        "all_reached": all(r["all_reached"] for r in reports),
    }


def _interval(ci: Sequence[float] | None) -> str:
    return "–" if ci is None else f"[{ci[0]:.2f}, {ci[1]:.2f}]"


def seeds_markdown(report: dict[str, Any]) -> str:
    """``report.md`` of a several-seed run: the effect per seed and over seeds, the spread."""
    eff = report["effect"]
    seeds = report["seeds"]
    share = eff["share_p_below_0_05"]
    lines = [
        f"# RMKT vs TMKT over {len(seeds)} seeds (seed 003, sections VI–VII)",
        "",
        f"Seeds {', '.join(map(str, seeds))}; per seed {report['participants']} simulated "
        f"participants × {report['trials']} demonstrations per modality, as in "
        "`seedSSS/report.md`.",
        "",
        "## The effect per seed",
        "",
        "| seed | RMKT mean var | TMKT mean var | ratio T/R | Hedges' g | p |",
        "|---|---|---|---|---|---|",
    ]
    per = {m: report["modalities"][m]["per_seed"]["var_mean"] for m in MODALITIES}
    for i, seed in enumerate(seeds):
        lines.append(
            f"| {seed} | {per['rmkt'][i]:.1f} | {per['tmkt'][i]:.1f} | {eff['ratios'][i]:.2f} "
            f"| {_fmt(eff['hedges_g'][i], 2)} | {_fmt(eff['p_values'][i], 4)} |"
        )
    lines += [
        "",
        "## Over seeds",
        "",
        f"- Ratio of the mean variances TMKT / RMKT: mean {eff['ratio_mean']:.2f}, 95 % "
        f"interval {_interval(eff['ratio_ci95'])} ({eff['ratio_ci95_method']}); bootstrap "
        f"{_interval(eff['ratio_ci95_bootstrap'])} ({eff['ratio_ci95_bootstrap_method']}). "
        f"Paper: {eff['paper_ratio_of']} = {eff['paper_ratio']:.2f}.",
        f"- Hedges' g (TMKT against RMKT, per seed): mean {_fmt(eff['hedges_g_mean'], 2)}.",
        f"- p < 0.05 in {_fmt(None if share is None else 100 * share, 0)} % of the seeds "
        f"({eff['p_value_test']}; paper p = {eff['paper_p_value']}).",
        "",
        "## Spread of the demonstrations and quality of the imitation (mean over seeds)",
        "",
        "| modality | mean GMR var | ripple [mm/s] | between-trial var | within-trial var "
        "| imitation velocity RMSE [mm/s] |",
        "|---|---|---|---|---|---|",
    ]
    for m in MODALITIES:
        r = report["modalities"][m]
        lines.append(
            f"| {m.upper()} | {_fmt(r['var_mean'])} (paper {r['paper_var_mean']}) | "
            f"{_fmt(r['ripple_mm_s'], 2)} | {_fmt(r['between_trial_var'])} | "
            f"{_fmt(r['within_trial_var'])} | {_fmt(r['imitation_velocity_rmse_mm_s'], 2)} |"
        )
    meth = report["methods"]
    lines += [
        "",
        f"- Between- and within-trial variance: {meth['between_within_var']}.",
        f"- Imitation velocity RMSE: {meth['imitation_velocity_rmse_mm_s']}.",
        f"- Ripple: {meth['ripple_mm_s']}.",
        "",
        "Figure: `figures/effect_over_seeds.png` (ratio and p per seed).",
        "",
    ]
    return "\n".join(lines)
