"""The delay sweep: TMKT demonstration, learning and imitation at growing delays, TDPA on/off."""

from __future__ import annotations

import dataclasses
import math
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

import numpy as np
from numpy.typing import NDArray

from telerehab.config.dump import to_toml
from telerehab.config.link import with_overrides
from telerehab.config.master import MasterConfig
from telerehab.config.slave import SlaveConfig
from telerehab.data import Dataset, EpisodeInfo
from telerehab.errors import ConfigError
from telerehab.experiments import figures
from telerehab.experiments.demonstrations import (
    TMKT_COLUMNS,
    SessionPlan,
    record_session,
    run_tmkt_trial_processes,
    tmkt_config,
)
from telerehab.experiments.imitation import run_imitation
from telerehab.experiments.modality import demonstrations_of
from telerehab.experiments.parallel import check_jobs, run_units
from telerehab.experiments.report_json import json_ready, write_report
from telerehab.learning.errors import TrainingDataError
from telerehab.learning.skill import LearnConfig, learn_skill, save_skill
from telerehab.link.zenoh_transport import free_loopback_port
from telerehab.passivity import PassivityMode
from telerehab.robot.side import SLAVE_COLUMNS
from telerehab.session import run_pair
from telerehab.teleoperator.build import build_operator, build_therapist
from telerehab.timing.clock import ClockMode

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
        clock: ``lockstep`` (one process, simulated time, deterministic) or ``realtime`` (each
            trial as two real processes over Zenoh on loopback, 1 kHz wall clock).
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
    clock: ClockMode = "lockstep"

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
        if self.clock not in ("lockstep", "realtime"):
            raise ConfigError(f"clock = {self.clock!r}: available lockstep, realtime")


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


Columns = dict[str, F64]
"""A trial's signals: the slave's columns prefixed ``slave_``, the master's ``master_``."""


def contact_metrics(run: Columns, dt_s: float, force_limit_n: float) -> dict[str, Any]:
    """Figures of the stiff-contact trial and the stability verdict (rule in the README).

    Unstable when the interaction force reached the slave's force limit, when the force
    still oscillates over the last 2 s (peak-to-peak about its 0.5 s moving average above 5 N)
    while the therapist pushes steadily, or when the link generated energy: the energy out of
    the network at both ports minus the energy into it (each side's own port observer, same
    tick) rose above ``GENERATED_ENERGY_J``.
    """
    force = run["slave_force_n"]
    window = round(OSCILLATION_WINDOW_S / dt_s)
    smooth = round(OSCILLATION_SMOOTH_S / dt_s)
    f_osc = oscillation(force, window, smooth)
    h_osc = oscillation(run["master_handle_m"], window, smooth)
    peak = float(np.abs(force).max())
    # The handle's wiggle is reported, not judged: with the rendered force saturated at the
    # device's limit the operator's own motor noise moves it (measured: 7 mm at 0 ms delay).
    generated = network_generated_j(
        run["master_energy_in_j"],
        run["master_energy_out_j"],
        run["slave_energy_in_j"],
        run["slave_energy_out_j"],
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
        "dissipated_j": float(run["master_pc_dissipated_j"][-1] + run["slave_pc_dissipated_j"][-1]),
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
    jobs: int = 1,
) -> dict[str, Any]:
    """Run every delay × passivity point; write the report, figures and datasets into ``out``.

    Args:
        out: the run folder.
        cfg: what to sweep.
        master: the master's base config.
        slave: the slave's base config.
        progress: called with a short line as each point finishes.
        sink: where the contact trials are logged (Rerun), or None.
        jobs: points run at once, each in a worker process (lockstep only: real-time trials
            must not share the CPU). The report is the same for any value.

    Returns:
        ``report.json``'s content (no wall-clock values: a seed repeats it).

    Raises:
        ConfigError: ``jobs`` is not a whole number ≥ 1, or > 1 with the real-time clock.
    """
    check_jobs(jobs)
    if jobs > 1 and cfg.clock == "realtime":
        raise ConfigError(
            f"jobs = {jobs}: the real-time sweep runs one point at a time (its trials are "
            "processes on the wall clock and would miss their deadlines sharing the CPU); "
            "use jobs = 1"
        )
    note = progress or (lambda _m: None)
    for sub in ("datasets", "models", "contact", "figures"):
        (out / sub).mkdir(parents=True, exist_ok=True)
    units = [
        _SweepPoint(out, cfg, master, slave, delay, mode)
        for delay in cfg.delays_ms
        for mode in cfg.passivity
    ]

    def done(index: int, result: tuple[dict[str, Any], Columns]) -> None:
        row = result[0]
        point = units[index]
        verdict = "stable" if row["stable"] else "unstable"
        note(f"{point.name}: {verdict}")

    results = run_units(_sweep_point, units, jobs, done)
    rows = [row for row, _run in results]
    examples: dict[str, Columns] = {
        point.mode: run
        for point, (_row, run) in zip(units, results, strict=True)
        if point.delay_ms == max(cfg.delays_ms)
    }
    if sink is not None:
        for point, (_row, run) in zip(units, results, strict=True):
            sink.log_signals(
                f"sweep/{point.name}/contact",
                {c: run[f"slave_{c}"] for c in ("s_m", "force_n", "drawer_m")},
                time_s=run["slave_time_s"],
                tick=run["slave_tick"],
            )
    limit = slave.safety.max_force_n
    report = {
        "experiment": "delay-sweep",
        "clock": cfg.clock,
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


@dataclass(frozen=True, slots=True)
class _SweepPoint:
    """One point of the sweep: everything its worker needs (picklable)."""

    out: Path
    cfg: SweepConfig
    master: MasterConfig
    slave: SlaveConfig
    delay_ms: float
    mode: PassivityMode

    @property
    def name(self) -> str:
        """The point's folder and file name, e.g. ``d50ms_tdpa``."""
        return f"d{self.delay_ms:g}ms_{self.mode}"


def _sweep_point(point: _SweepPoint) -> tuple[dict[str, Any], Columns]:
    """Demonstrations, the stiff contact, learning and imitation at one delay and setting.

    Depends on the point alone (its seeds come from the configs), so that the sweep gives the
    same rows whether the points run in turn or in worker processes.

    Returns:
        (the report row, the stiff-contact trial's columns).
    """
    out, cfg, delay, mode, name = point.out, point.cfg, point.delay_ms, point.mode, point.name
    mcfg, scfg = link_configs(point.master, point.slave, delay, cfg, mode)
    limit = point.slave.safety.max_force_n
    dataset = Dataset.create(out / "datasets" / name)
    plan = SessionPlan(
        participants=(cfg.participant,),
        trials=cfg.trials,
        modalities=("tmkt",),
        trial_duration_s=cfg.trial_duration_s + 2e-3 * delay,
    )
    realtime = cfg.clock == "realtime"
    if realtime:
        files = _process_configs(out / "configs" / name, name, mcfg, tmkt_config(scfg))
        infos = record_session(
            dataset, mcfg, scfg, plan, processes=True,
            master_config=str(files[0]), slave_config=str(files[1]),
        )
    else:
        infos = record_session(dataset, mcfg, scfg, plan)
    row: dict[str, Any] = {
        "delay_ms": delay,
        "passivity": mode,
        "jitter_ms": delay * cfg.jitter_pct / 100.0,
        "loss_pct": cfg.loss_pct,
    }
    row.update(demo_metrics(dataset, infos, mcfg.reflection.force_scale))
    run = (
        _contact_trial_processes(out / "configs" / name, name, mcfg, scfg, cfg)
        if realtime
        else _contact_trial(mcfg, scfg, cfg)
    )
    contact = contact_metrics(run, scfg.sim.timestep_s, limit)
    np.savez(out / "contact" / f"{name}.npz", **run)  # type: ignore[arg-type]
    row.update({f"contact_{k}": v for k, v in contact.items()})
    row["peak_force_n"] = max(row["demo_peak_force_n"], contact["peak_force_n"])
    row["energy_dissipated_j"] = row["demo_dissipated_j"] + contact["dissipated_j"]
    row["stable"] = bool(contact["stable"] and row["demo_peak_force_n"] < limit)
    row.update(_learn_and_imitate(out, name, dataset, infos, LearnConfig(seed=cfg.seed), scfg, cfg))
    return row, run


def _smallest_unstable(rows: list[dict[str, Any]], mode: str) -> float | None:
    bad = [r["delay_ms"] for r in rows if r["passivity"] == mode and not r["stable"]]
    return min(bad) if bad else None


def _contact_configs(
    mcfg: MasterConfig, scfg: SlaveConfig, cfg: SweepConfig
) -> tuple[MasterConfig, SlaveConfig]:
    """The stiff-contact condition: the drawer blocked, the therapist pushing on at the end."""
    blocked = dataclasses.replace(
        tmkt_config(scfg), drawer=dataclasses.replace(scfg.drawer, blocked_at_m=BLOCKED_AT_M)
    )
    return dataclasses.replace(mcfg, push_after_reference_n=cfg.push_n), blocked


def _contact_duration_s(mcfg: MasterConfig, cfg: SweepConfig) -> float:
    therapist = build_therapist(mcfg, participant=cfg.participant, trial=0)
    return therapist.reference.end_s + 5.0 + 2e-3 * max(cfg.delays_ms)


def _contact_trial(mcfg: MasterConfig, scfg: SlaveConfig, cfg: SweepConfig) -> Columns:
    pushing, blocked = _contact_configs(mcfg, scfg, cfg)
    operator = build_operator(pushing, participant=cfg.participant, trial=0)
    result = run_pair(pushing, blocked, operator, _contact_duration_s(mcfg, cfg), "lockstep")
    st, mt = result.slave.table, result.master.table
    run = {f"slave_{c}": st.column(c) for c in st.columns}
    run.update({f"master_{c}": mt.column(c) for c in mt.columns})
    return run


def _process_configs(
    folder: Path, name: str, mcfg: MasterConfig, scfg: SlaveConfig
) -> tuple[Path, Path]:
    """The two processes' TOML files of one sweep point: its configs, on a free loopback port."""
    folder.mkdir(parents=True, exist_ok=True)
    endpoint = f"tcp/127.0.0.1:{free_loopback_port()}"
    session = "sweep-" + name.replace(".", "p")
    files = []
    for role, side in (("master", mcfg), ("slave", scfg)):
        network = dataclasses.replace(
            side.link.network,
            listen=(endpoint,) if role == "slave" else (),
            connect=(endpoint,) if role == "master" else (),
        )
        link = dataclasses.replace(side.link, session_id=session, network=network)
        path = folder / f"{role}.toml"
        path.write_text(to_toml(dataclasses.replace(side, link=link)))
        files.append(path)
    return files[0], files[1]


def _contact_trial_processes(
    folder: Path, name: str, mcfg: MasterConfig, scfg: SlaveConfig, cfg: SweepConfig
) -> Columns:
    """The stiff contact as two real-time processes over Zenoh; master columns on slave time."""
    pushing, blocked = _contact_configs(mcfg, scfg, cfg)
    master_toml, slave_toml = _process_configs(folder / "contact", name, pushing, blocked)
    therapist = build_therapist(mcfg, participant=cfg.participant, trial=0)
    rows: list[tuple[float, ...]] = []
    with tempfile.TemporaryDirectory(prefix="telerehab-contact-") as work:
        run_tmkt_trial_processes(
            str(master_toml), str(slave_toml), cfg.participant, 0,
            _contact_duration_s(mcfg, cfg), cfg.seed, Path(work), therapist.reference,
            blocked.patient, rows.append,
        )
    table = np.array(rows, dtype=float).reshape(-1, len(TMKT_COLUMNS))
    n_slave = len(SLAVE_COLUMNS)
    run = {f"slave_{c}": table[:, i] for i, c in enumerate(SLAVE_COLUMNS)}
    run.update({c: table[:, i] for i, c in enumerate(TMKT_COLUMNS) if i >= n_slave})
    run["master_hand_force_n"] = run.pop("hand_force_n")
    return run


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
    examples: dict[str, Columns],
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
    for mode, run in examples.items():
        traces.append(
            (
                mode,
                run["slave_time_s"],
                run["slave_s_m"],
                run["master_cmd_position_m"],
                run["slave_force_n"],
                run["master_rendered_force_n"],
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
