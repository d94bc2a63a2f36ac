"""The delay sweep: TMKT demonstration, learning and imitation at growing delays, TDPA on/off."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

import numpy as np
from numpy.typing import NDArray

from telerehab.config.link import with_overrides
from telerehab.config.master import MasterConfig
from telerehab.config.slave import SlaveConfig
from telerehab.control.passivity import PassivityMode
from telerehab.data import Dataset, EpisodeInfo
from telerehab.errors import ConfigError
from telerehab.experiments import figures
from telerehab.experiments.demonstrations import SessionPlan, record_session, tmkt_config
from telerehab.experiments.imitation import run_imitation
from telerehab.experiments.modality import demonstrations_of
from telerehab.experiments.report_json import json_ready, write_report
from telerehab.humans.contact import KeepPushing
from telerehab.learning.errors import TrainingDataError
from telerehab.learning.skill import LearnConfig, learn_skill, save_skill
from telerehab.teleop.master_side import MasterSide
from telerehab.teleop.session import build_therapist, run_pair
from telerehab.teleop.slave_side import SlaveSide

if TYPE_CHECKING:
    from telerehab.viz import Sink

F64 = NDArray[np.float64]
OPENED_M: Final = 0.24
"""A demonstration opened the drawer when it ended past this [m]."""
BLOCKED_AT_M: Final = 0.20
"""The stiff-contact condition: an obstacle stops the drawer here while the therapist pushes on."""
OSCILLATION_WINDOW_S: Final = 2.0
OSCILLATION_SMOOTH_S: Final = 0.5
OSCILLATION_FORCE_N: Final = 5.0
GENERATED_ENERGY_J: Final = 0.5
"""Unstable when the link generated more than this energy (the network's energy growth) [J].

Measured in the stiff contact without passivity control: 0.14 J at 0 ms (the one tick of any
sampled loop), 1.5 J at 5 ms, 6 J at 20 ms; with TDPA at most E_tol (1 mJ) at every delay."""


@dataclass(frozen=True, slots=True)
class SweepConfig:
    """What the delay sweep runs.

    Attributes:
        delays_ms: one-way delays, each direction [ms].
        jitter_pct: jitter as a percentage of the delay (uniform, order kept).
        loss_pct: Bernoulli loss [%] per direction.
        passivity: the settings compared.
        trials: TMKT demonstrations per delay and setting.
        participant: who demonstrates.
        seed: the sweep's seed.
        trial_duration_s: length of a demonstration [s] (the delay is added on top, so the
            therapist has the same time after seeing the task).
        imitation_duration_s: length of an imitation run [s].
        push_n: the extra push into the obstacle in the stiff-contact condition [N].
    """

    delays_ms: tuple[float, ...] = (0.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0, 400.0)
    jitter_pct: float = 10.0
    loss_pct: float = 2.0
    passivity: tuple[PassivityMode, ...] = ("off", "tdpa")
    trials: int = 3
    participant: int = 1
    seed: int = 0
    trial_duration_s: float = 10.0
    imitation_duration_s: float = 12.0
    push_n: float = 5.0

    def __post_init__(self) -> None:
        if not self.delays_ms or any(not (0.0 <= d <= 2000.0) for d in self.delays_ms):
            raise ConfigError(f"delays_ms = {self.delays_ms}: need values in 0 … 2000 ms")
        if not 0.0 <= self.jitter_pct <= 100.0:
            raise ConfigError(f"jitter_pct = {self.jitter_pct}: need 0 … 100")
        if not 0.0 <= self.loss_pct < 100.0:
            raise ConfigError(f"loss_pct = {self.loss_pct}: need 0 … < 100")
        bad = [p for p in self.passivity if p not in ("off", "tdpa")]
        if bad or not self.passivity:
            raise ConfigError(f"passivity = {self.passivity}: available off, tdpa")
        if not 1 <= self.trials <= 100:
            raise ConfigError(f"trials = {self.trials}: need 1 … 100")


def link_configs(
    master: MasterConfig,
    slave: SlaveConfig,
    delay_ms: float,
    cfg: SweepConfig,
    passivity: PassivityMode,
) -> tuple[MasterConfig, SlaveConfig]:
    """Both sides with the sweep point's impairment in both directions and its passivity."""
    jitter = delay_ms * cfg.jitter_pct / 100.0
    loss = cfg.loss_pct / 100.0
    out = []
    for side in (master, slave):
        link = with_overrides(side.link, delay_ms=delay_ms, jitter_ms=jitter, loss=loss)
        out.append(
            dataclasses.replace(
                side,
                link=link,
                seed=cfg.seed,
                passivity=dataclasses.replace(side.passivity, mode=passivity),
            )
        )
    m, s = out
    assert isinstance(m, MasterConfig) and isinstance(s, SlaveConfig)
    return m, s


def oscillation(signal: F64, window: int, smooth: int) -> float:
    """Peak-to-peak of what is faster than ``smooth`` samples in the last ``window`` samples.

    The signal minus its centred moving average over ``smooth`` samples: a slow creep (the
    therapist's correction still integrating, the handle drifting to its stop) is not an
    oscillation; what changes within a fraction of a second is.
    """
    tail = np.asarray(signal[-window:], dtype=np.float64)
    if tail.size <= smooth or smooth < 2:
        return 0.0
    mean = np.convolve(tail, np.ones(smooth) / smooth, mode="valid")
    half = smooth // 2
    resid = tail[half : half + mean.size] - mean
    return float(resid.max() - resid.min())


def network_generated_j(
    master_in_j: F64, master_out_j: F64, slave_in_j: F64, slave_out_j: F64
) -> float:
    """The most energy the link created: max over ticks of (out − in) summed over both ports [J].

    A passive network never gives out more than it took in; a delayed direct force reflection
    does (the energy growth behind its instability). The two sides' rows are the same ticks
    in lockstep; the shorter run bounds the comparison.
    """
    n = min(master_in_j.size, slave_in_j.size)
    if n == 0:
        return 0.0
    out = master_out_j[:n] + slave_out_j[:n]
    return float(np.max(out - master_in_j[:n] - slave_in_j[:n]))


def contact_metrics(master: MasterSide, slave: SlaveSide, force_limit_n: float) -> dict[str, Any]:
    """Figures of the stiff-contact trial and the stability verdict (rule in the README).

    Unstable when the interaction force reached the slave's force limit, when the force
    still oscillates over the last 2 s (peak-to-peak about its 0.5 s moving average above 5 N)
    while the therapist pushes steadily, or when the link generated energy: the energy out of
    the network at both ports minus the energy into it (each side's own port observer, same
    tick) rose above ``GENERATED_ENERGY_J``.
    """
    st, mt = slave.table, master.table
    force = st.column("force_n")
    window = round(OSCILLATION_WINDOW_S / slave.dt_s)
    smooth = round(OSCILLATION_SMOOTH_S / slave.dt_s)
    f_osc = oscillation(force, window, smooth)
    h_osc = oscillation(mt.column("handle_m"), window, smooth)
    peak = float(np.abs(force).max())
    # The handle's wiggle is reported, not judged: with the rendered force saturated at the
    # device's limit the operator's own motor noise moves it (measured: 7 mm at 0 ms delay).
    generated = network_generated_j(
        mt.column("energy_in_j"),
        mt.column("energy_out_j"),
        st.column("energy_in_j"),
        st.column("energy_out_j"),
    )
    unstable = (
        peak >= force_limit_n or f_osc > OSCILLATION_FORCE_N or generated > GENERATED_ENERGY_J
    )
    return {
        "peak_force_n": peak,
        "network_generated_j": generated,
        "force_oscillation_n": f_osc,
        "handle_oscillation_m": h_osc,
        "stable": not unstable,
        "dissipated_j": master.passivity.dissipated_j + slave.passivity.dissipated_j,
    }


def demo_metrics(
    dataset: Dataset, infos: Sequence[EpisodeInfo], force_scale: float
) -> dict[str, float]:
    """RMS master–slave position error, rendered–measured force error, peaks, over the demos."""
    pos_err, force_err, peak, opened, dissipated = [], [], 0.0, [], 0.0
    generated = 0.0
    for info in infos:
        ep = dataset.load(info.episode_id)
        engaged = ep.column("hold") == 0.0
        xs = ep.column("s_m")
        xm = ep.column("master_cmd_position_m")
        ok = engaged & np.isfinite(xm)
        # The master's command is in slave coordinates; the slave re-anchors at engagement.
        offset = float(np.median((xs - xm)[ok][:50])) if ok.any() else 0.0
        pos_err.append((xs - xm - offset)[ok])
        rendered = ep.column("master_rendered_force_n")
        measured = force_scale * ep.column("force_n")
        force_err.append((rendered - measured)[ok])
        peak = max(peak, float(np.abs(ep.column("force_n")).max()))
        opened.append(float(ep.column("drawer_m")[-1]) >= OPENED_M)
        dissipated += float(
            ep.column("pc_dissipated_j")[-1] + ep.column("master_pc_dissipated_j")[-1]
        )
        generated = max(
            generated,
            network_generated_j(
                ep.column("master_energy_in_j"),
                ep.column("master_energy_out_j"),
                ep.column("energy_in_j"),
                ep.column("energy_out_j"),
            ),
        )
    pe = np.concatenate(pos_err) if pos_err else np.zeros(1)
    fe = np.concatenate(force_err) if force_err else np.zeros(1)
    return {
        "rms_position_error_mm": 1e3 * float(np.sqrt(np.mean(pe * pe))),
        "rms_force_error_n": float(np.sqrt(np.mean(fe * fe))),
        "demo_peak_force_n": peak,
        "drawer_opened": bool(all(opened)),
        "demos_opened": int(sum(opened)),
        "demo_dissipated_j": dissipated,
        "demo_network_generated_j": generated,
    }


def run_delay_sweep(
    out: Path,
    cfg: SweepConfig,
    master: MasterConfig,
    slave: SlaveConfig,
    *,
    progress: Callable[[str], None] | None = None,
    sink: Sink | None = None,
) -> dict[str, Any]:
    """Run every delay × passivity point; write the report, figures and datasets into ``out``.

    Returns:
        ``report.json``'s content (no wall-clock values: a seed repeats it).
    """
    note = progress or (lambda _m: None)
    for sub in ("datasets", "models", "contact", "figures"):
        (out / sub).mkdir(parents=True, exist_ok=True)
    rows: list[dict[str, Any]] = []
    examples: dict[str, tuple[MasterSide, SlaveSide]] = {}
    limit = slave.safety.max_force_n
    learn_cfg = LearnConfig(seed=cfg.seed)
    for delay in cfg.delays_ms:
        for mode in cfg.passivity:
            name = f"d{delay:g}ms_{mode}"
            mcfg, scfg = link_configs(master, slave, delay, cfg, mode)
            dataset = Dataset.create(out / "datasets" / name)
            plan = SessionPlan(
                participants=(cfg.participant,),
                trials=cfg.trials,
                modalities=("tmkt",),
                trial_duration_s=cfg.trial_duration_s + 2e-3 * delay,
            )
            infos = record_session(dataset, mcfg, scfg, plan)
            note(f"{name}: demonstrations")
            row: dict[str, Any] = {
                "delay_ms": delay,
                "passivity": mode,
                "jitter_ms": delay * cfg.jitter_pct / 100.0,
                "loss_pct": cfg.loss_pct,
            }
            row.update(demo_metrics(dataset, infos, mcfg.reflection.force_scale))
            contact_master, contact_slave = _contact_trial(mcfg, scfg, cfg)
            contact = contact_metrics(contact_master, contact_slave, limit)
            if delay == max(cfg.delays_ms):
                examples[mode] = (contact_master, contact_slave)
            _save_contact(out / "contact" / f"{name}.npz", contact_master, contact_slave)
            note(f"{name}: stiff contact")
            row.update({f"contact_{k}": v for k, v in contact.items()})
            row["peak_force_n"] = max(row["demo_peak_force_n"], contact["peak_force_n"])
            row["energy_dissipated_j"] = row["demo_dissipated_j"] + contact["dissipated_j"]
            row["stable"] = bool(contact["stable"] and row["demo_peak_force_n"] < limit)
            row.update(_learn_and_imitate(out, name, dataset, infos, learn_cfg, scfg, cfg))
            note(f"{name}: imitation")
            rows.append(row)
            if sink is not None:
                st = contact_slave.table
                sink.log_signals(
                    f"sweep/{name}/contact",
                    {c: st.column(c) for c in ("s_m", "force_n", "drawer_m")},
                    time_s=st.column("time_s"),
                    tick=st.column("tick"),
                )
    report = {
        "experiment": "delay-sweep",
        "seed": cfg.seed,
        "trials": cfg.trials,
        "jitter_pct": cfg.jitter_pct,
        "loss_pct": cfg.loss_pct,
        "force_limit_n": limit,
        "stability_rule": (
            "unstable if the interaction force reaches the slave's force limit, or if in the "
            "stiff-contact trial the force still oscillates over the last "
            f"{OSCILLATION_WINDOW_S:g} s (peak-to-peak about its "
            f"{OSCILLATION_SMOOTH_S:g} s moving average > {OSCILLATION_FORCE_N:g} N) while the "
            "therapist pushes steadily, or if the link generated more than "
            f"{GENERATED_ENERGY_J:g} J (energy out of the network at both ports minus energy "
            "in, from the port observers, which run with passivity control off too)"
        ),
        "rows": rows,
        "smallest_unstable_delay_ms": {
            mode: _smallest_unstable(rows, mode) for mode in cfg.passivity
        },
    }
    report = json_ready(report)
    _figures(out / "figures", rows, cfg, examples)
    return write_report(out, report, report_markdown(report))


def _smallest_unstable(rows: list[dict[str, Any]], mode: str) -> float | None:
    bad = [r["delay_ms"] for r in rows if r["passivity"] == mode and not r["stable"]]
    return min(bad) if bad else None


def _contact_trial(
    mcfg: MasterConfig, scfg: SlaveConfig, cfg: SweepConfig
) -> tuple[MasterSide, SlaveSide]:
    therapist = build_therapist(mcfg, participant=cfg.participant, trial=0)
    blocked = dataclasses.replace(
        tmkt_config(scfg), drawer=dataclasses.replace(scfg.drawer, blocked_at_m=BLOCKED_AT_M)
    )
    operator = KeepPushing(therapist, push_n=cfg.push_n)
    duration = therapist.reference.end_s + 5.0 + 2e-3 * max(cfg.delays_ms)
    result = run_pair(mcfg, blocked, operator, duration, "lockstep")
    return result.master, result.slave


def _save_contact(path: Path, master: MasterSide, slave: SlaveSide) -> None:
    arrays = {f"slave_{c}": slave.table.column(c) for c in slave.table.columns}
    arrays.update({f"master_{c}": master.table.column(c) for c in master.table.columns})
    np.savez(path, **arrays)  # type: ignore[arg-type]


def _learn_and_imitate(
    out: Path,
    name: str,
    dataset: Dataset,
    infos: Sequence[EpisodeInfo],
    learn_cfg: LearnConfig,
    scfg: SlaveConfig,
    cfg: SweepConfig,
) -> dict[str, Any]:
    try:
        demos = demonstrations_of(dataset, infos, learn_cfg)
        skill = learn_skill(demos, learn_cfg, metadata={"sweep_point": name})
    except TrainingDataError as exc:
        return {"gmr_var_mean": None, "imitation_reached": False, "imitation_error": str(exc)}
    save_skill(out / "models" / f"{name}.npz", skill)
    result = run_imitation(scfg, skill, cfg.imitation_duration_s)
    return {
        "gmr_var_mean": result.var_mean_m2_s2 * 1e6,
        "imitation_reached": result.reached,
        "imitation_final_position_m": result.final_position_m,
        "imitation_goal_m": result.goal_m,
    }


_PLOTTED: Final = (
    ("rms_position_error_mm", "RMS master–slave position error [mm]"),
    ("rms_force_error_n", "RMS rendered − measured force [N]"),
    ("peak_force_n", "peak interaction force [N]"),
    ("energy_dissipated_j", "energy dissipated by the PC [J]"),
    ("gmr_var_mean", "mean GMR variance [(mm/s)²]"),
    ("contact_force_oscillation_n", "contact: force oscillation (last 2 s) [N]"),
    ("contact_network_generated_j", "contact: energy the link generated [J]"),
)


def _figures(
    folder: Path,
    rows: list[dict[str, Any]],
    cfg: SweepConfig,
    examples: dict[str, tuple[MasterSide, SlaveSide]],
) -> None:
    series: dict[str, tuple[str, dict[str, tuple[list[float], list[float]]]]] = {}
    for key, label in _PLOTTED:
        series[key] = (
            label,
            {
                str(mode): (
                    [r["delay_ms"] for r in rows if r["passivity"] == mode],
                    [
                        r[key] if r[key] is not None else math.nan
                        for r in rows
                        if r["passivity"] == mode
                    ],
                )
                for mode in cfg.passivity
            },
        )
    figures.metrics_vs_delay_figure(folder / "metrics_vs_delay.png", series)
    traces = []
    for mode, (master, slave) in examples.items():
        traces.append(
            (
                mode,
                slave.table.column("time_s"),
                slave.table.column("s_m"),
                master.table.column("cmd_position_m"),
                slave.table.column("force_n"),
                master.table.column("rendered_force_n"),
            )
        )
    if traces:
        figures.contact_traces_figure(
            folder / "contact_largest_delay.png",
            traces,
            f"stiff contact at {max(cfg.delays_ms):g} ms one-way",
        )


def report_markdown(report: dict[str, Any]) -> str:
    """``report.md``: the sweep table and what it shows."""
    rows = report["rows"]
    lines = [
        "# Delay sweep: TMKT with and without time-domain passivity",
        "",
        f"Seed {report['seed']}; per point {report['trials']} TMKT demonstrations, one "
        f"stiff-contact trial (the drawer blocked at {1e3 * BLOCKED_AT_M:.0f} mm while the "
        f"therapist keeps pushing), a skill learned from the demonstrations and one imitation. "
        f"Jitter {report['jitter_pct']:g} % of the delay, loss {report['loss_pct']:g} % per "
        "direction; the delay is one-way, in each direction.",
        "",
        f"Stability rule: {report['stability_rule']}.",
        "",
        "| delay [ms] | passivity | stable | RMS pos. err [mm] | RMS force err [N] "
        "| peak force [N] | contact osc. [N] | link generated [J] | PC energy [J] | opened "
        "| GMR var [(mm/s)²] | imitation |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        var = "–" if r["gmr_var_mean"] is None else f"{r['gmr_var_mean']:.1f}"
        lines.append(
            f"| {r['delay_ms']:g} | {r['passivity']} | {'yes' if r['stable'] else 'NO'} | "
            f"{r['rms_position_error_mm']:.1f} | {r['rms_force_error_n']:.2f} | "
            f"{r['peak_force_n']:.1f} | {r['contact_force_oscillation_n']:.1f} | "
            f"{r['contact_network_generated_j']:.3f} | {r['energy_dissipated_j']:.3f} | "
            f"{r['demos_opened']}/{report['trials']} | {var} | "
            f"{'reached' if r['imitation_reached'] else 'no'} |"
        )
    smallest = report["smallest_unstable_delay_ms"]
    lines += ["", "## What it shows", ""]
    for mode, value in smallest.items():
        if value is None:
            lines.append(f"- {mode}: stable at every delay of the sweep.")
        else:
            lines.append(f"- {mode}: first unstable at {value:g} ms one-way.")
    lines += [
        "",
        "Figures: `figures/metrics_vs_delay.png` (each metric against delay, one line per "
        "setting), `figures/contact_largest_delay.png` (the stiff contact at the largest delay "
        "with and without passivity).",
        "",
    ]
    return "\n".join(lines)
