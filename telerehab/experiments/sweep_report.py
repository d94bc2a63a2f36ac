"""The delay sweep's report: its figures and ``report.md``."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Final

from telerehab.experiments import figures
from telerehab.experiments.sweep_config import SweepConfig
from telerehab.experiments.sweep_metrics import Columns
from telerehab.experiments.sweep_point import BLOCKED_AT_M


def smallest_unstable(rows: list[dict[str, Any]], mode: str) -> float | None:
    """The smallest delay [ms] at which ``mode`` was unstable; None if stable throughout."""
    bad = [r["delay_ms"] for r in rows if r["passivity"] == mode and not r["stable"]]
    return min(bad) if bad else None


_PLOTTED: Final = (
    ("rms_position_error_mm", "RMS master–slave position error [mm]"),
    ("rms_force_error_n", "RMS rendered − measured force [N]"),
    ("peak_force_n", "peak interaction force [N]"),
    ("energy_dissipated_j", "energy dissipated by the PC [J]"),
    ("gmr_var_mean", "mean GMR variance [(mm/s)²]"),
    ("contact_force_oscillation_n", "contact: force oscillation (last 2 s) [N]"),
    ("contact_network_generated_j", "contact: energy the link generated [J]"),
)


def write_figures(
    folder: Path,
    rows: list[dict[str, Any]],
    cfg: SweepConfig,
    examples: dict[str, Columns],
) -> None:
    """Write the metrics-against-delay figure and the stiff contact at the largest delay."""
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
