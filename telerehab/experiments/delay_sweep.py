"""The delay sweep: TMKT demonstration, learning and imitation at growing delays, per passivity."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from telerehab.config.master import MasterConfig
from telerehab.config.slave import SlaveConfig
from telerehab.errors import ConfigError
from telerehab.experiments.parallel import check_jobs, run_units
from telerehab.experiments.report_json import json_ready, write_report
from telerehab.experiments.stability import RULE
from telerehab.experiments.sweep_config import SweepConfig
from telerehab.experiments.sweep_metrics import Columns
from telerehab.experiments.sweep_point import SweepPoint, run_sweep_point
from telerehab.experiments.sweep_report import report_markdown, smallest_unstable, write_figures

if TYPE_CHECKING:
    from telerehab.viz import Sink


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
        SweepPoint(out, cfg, master, slave, delay, mode)
        for delay in cfg.delays_ms
        for mode in cfg.passivity
    ]

    def done(index: int, result: tuple[dict[str, Any], Columns]) -> None:
        row = result[0]
        point = units[index]
        verdict = "stable" if row["stable"] else "not stable: " + ", ".join(row["unstable_reasons"])
        note(f"{point.name}: {verdict}")

    results = run_units(run_sweep_point, units, jobs, done)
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
        "stability_rule": RULE,
        "rows": rows,
        "smallest_unstable_delay_ms": {
            mode: smallest_unstable(rows, mode) for mode in cfg.passivity
        },
        "smallest_physically_unstable_delay_ms": {
            mode: smallest_unstable(rows, mode, physics_only=True) for mode in cfg.passivity
        },
    }
    report = json_ready(report)
    write_figures(out / "figures", rows, cfg, examples)
    return write_report(out, report, report_markdown(report))
