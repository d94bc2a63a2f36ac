"""The delay sweep's report: its figures and ``report.md``."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Final

from telerehab.experiments import figures
from telerehab.experiments.stability import PHYSICS_REASONS
from telerehab.experiments.sweep_config import SweepConfig
from telerehab.experiments.sweep_metrics import Columns
from telerehab.experiments.sweep_point import BLOCKED_AT_M


def smallest_unstable(
    rows: list[dict[str, Any]], mode: str, physics_only: bool = False
) -> float | None:
    """The smallest delay [ms] at which ``mode`` was not stable; None if stable throughout.

    With ``physics_only``, a point counts only for energy, oscillation or the force limit, not
    for the guard's activity alone.
    """
    bad = [
        r["delay_ms"]
        for r in rows
        if r["passivity"] == mode
        and not r["stable"]
        and (not physics_only or set(r["unstable_reasons"]) & set(PHYSICS_REASONS))
    ]
    return min(bad) if bad else None


_PLOTTED: Final = (
    ("rms_position_error_mm", "RMS master–slave position error [mm]"),
    ("rms_force_error_n", "RMS rendered − measured force [N]"),
    ("peak_force_n", "peak interaction force [N]"),
    ("energy_dissipated_j", "energy dissipated by the PC [J]"),
    ("gmr_var_mean", "mean GMR variance [(mm/s)²]"),
    ("channel_energy_generated_j", "energy the channel generated, raw audit [J]"),
    ("oscillation_n", "largest force spectral line ≥ 1 Hz [N]"),
    ("guard_active_ticks", "ticks at the force or speed limit"),
    ("contact_observer_generated_j", "contact: the observers' generated energy [J]"),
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
        "# Delay sweep: TMKT without passivity, with the master-port damper alone, with TDPA",
        "",
        f"Seed {report['seed']}; per point {report['trials']} TMKT demonstrations, one "
        f"stiff-contact trial (the drawer blocked at {1e3 * BLOCKED_AT_M:.0f} mm while the "
        f"therapist keeps pushing), a skill learned from the demonstrations and one imitation. "
        f"Jitter {report['jitter_pct']:g} % of the delay, loss {report['loss_pct']:g} % per "
        "direction; the delay is one-way, in each direction. `off_damped` is `off` with TDPA's "
        "master-port damper: what damping alone does.",
        "",
        f"Stability rule: {report['stability_rule']}.",
        "",
        "| delay [ms] | passivity | stable | why not | channel generated [J] | osc. [N] @ [Hz] "
        "| guard ticks (force/speed) | peak force [N] | RMS pos. err [mm] | RMS force err [N] "
        "| observers' generated, contact [J] | PC energy [J] | opened | GMR var [(mm/s)²] "
        "| imitation |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        var = "–" if r["gmr_var_mean"] is None else f"{r['gmr_var_mean']:.1f}"
        why = ", ".join(r["unstable_reasons"]) or "–"
        lines.append(
            f"| {r['delay_ms']:g} | {r['passivity']} | {'yes' if r['stable'] else 'NO'} | "
            f"{why} | {r['channel_energy_generated_j']:.3f} | "
            f"{r['oscillation_n']:.2f} @ {r['oscillation_hz']:.1f} | "
            f"{r['guard_active_ticks']} ({r['force_limit_ticks']}/{r['speed_limit_ticks']}) | "
            f"{r['peak_force_n']:.1f} | {r['rms_position_error_mm']:.1f} | "
            f"{r['rms_force_error_n']:.2f} | {r['contact_observer_generated_j']:.3f} | "
            f"{r['energy_dissipated_j']:.3f} | {r['demos_opened']}/{report['trials']} | {var} | "
            f"{'reached' if r['imitation_reached'] else 'no'} |"
        )
    smallest = report["smallest_unstable_delay_ms"]
    physics = report["smallest_physically_unstable_delay_ms"]
    lines += ["", "## What it shows", ""]
    for mode, value in smallest.items():
        if value is None:
            lines.append(f"- {mode}: stable at every delay of the sweep.")
            continue
        bad = [r for r in rows if r["passivity"] == mode and not r["stable"]]
        why = "; ".join(
            f"{r['delay_ms']:g} ms: {', '.join(r['unstable_reasons'])}" for r in bad
        )
        first = physics[mode]
        lines.append(
            f"- {mode}: first not stable at {value:g} ms one-way ({why}); first unstable in "
            "the physics (energy, oscillation or the force limit, the guard aside): "
            + ("none" if first is None else f"{first:g} ms")
            + "."
        )
    lines += [
        "",
        "Why: `energy` = the channel gave out more than it took in (raw force × velocity at "
        "both ports); `oscillation` = a sustained spectral line in the wrist force; `guard` = "
        "the safety layer's force or speed limit acted (held under the limit by the guard, "
        "not by the physics); `force limit` = the force reached the limit. The observers' "
        "generated energy is the passivity controllers' own bookkeeping, shown, not judged.",
        "",
        "Figures: `figures/metrics_vs_delay.png` (each metric against delay, one line per "
        "setting), `figures/contact_largest_delay.png` (the stiff contact at the largest delay "
        "per setting).",
        "",
    ]
    return "\n".join(lines)
