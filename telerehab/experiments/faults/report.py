"""The faults experiment's report: ``report.json``'s layout, the markdown tables, the figures."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from telerehab.experiments.faults.live import LiveSession
from telerehab.experiments.faults.plan import FaultName, FaultsConfig
from telerehab.experiments.faults.verdict import Limits, ms


def report_json(
    cfg: FaultsConfig, limits: Limits, rows: list[dict[str, Any]], wall_s: float
) -> dict[str, Any]:
    """The report as written to ``report.json``: the settings, the limits, one row per fault."""
    return {
        "experiment": "faults",
        "seed": cfg.seed,
        "config": {
            "faults": list(cfg.faults),
            "participant": cfg.participant,
            "trial_s": cfg.trial_s,
            "trigger_drawer_m": cfg.trigger_drawer_m,
            "outages_s": [list(w) for w in cfg.outages_s()],
            "delay_steps_s": [list(s) for s in cfg.delay_steps_s],
            "burst_p_good_to_bad": cfg.burst_p_good_to_bad,
            "burst_p_bad_to_good": cfg.burst_p_bad_to_good,
            "clock_jumps_s": [list(s) for s in cfg.clock_jumps_s],
            "router_down_s": cfg.router_down_s,
        },
        "limits": {
            "watchdog_timeout_ms": ms(limits.watchdog_timeout_s),
            "hold_deadline_ms": ms(limits.hold_deadline_s),
            "hold_margin_ticks": limits.margin_ticks,
            "max_force_n": limits.max_force_n,
            "max_speed_m_s": limits.max_speed_m_s,
        },
        "clock": (
            "real time: both processes tick at 1 kHz on their monotonic clocks; fault times are "
            "session time (seconds since a side first heard from its peer) or events (the "
            "drawer's opening in the feedback); kills, restarts and the router's down time are "
            "wall-clock; time_to_hold_ms is counted in the slave's ticks, "
            "time_to_hold_wall_ms on the measured wall time of those ticks"
        ),
        "rows": rows,
        "all_passed": all(r["passed"] for r in rows),
        "wall_s": round(wall_s, 1),
    }


def _cell(value: Any, fmt: str = "{}") -> str:
    if value is None:
        return "–"
    if isinstance(value, bool):
        return "yes" if value else "no"
    return fmt.format(value)


def report_markdown(report: dict[str, Any]) -> str:
    """The tables a person reads."""
    limits = report["limits"]
    lines = [
        f"# Faults against a live TMKT session (seed {report['seed']})",
        "",
        f"Watchdog {limits['watchdog_timeout_ms']:g} ms (a hold passes within "
        f"{limits['hold_deadline_ms']:g} ms: {limits['hold_margin_ticks']} ticks of margin); "
        f"force limit {limits['max_force_n']:g} N, speed limit {limits['max_speed_m_s']:g} m/s. "
        + report["clock"] + ".",
        "",
        "| fault | hold needed | time to hold [ms] (wall) | peak force [N] (run) | "
        "peak speed [m/s] (run) | recovered | drawer opened | episodes lost | passed |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in report["rows"]:
        hold = _cell(r.get("time_to_hold_ms"), "{:.0f}")
        if r.get("time_to_hold_wall_ms") is not None:
            hold += f" ({r['time_to_hold_wall_ms']:.1f})"
        force = _cell(r.get("peak_force_n"), "{:.1f}")
        if r.get("session_peak_force_n") is not None:
            force += f" ({r['session_peak_force_n']:.1f})"
        speed = _cell(r.get("peak_speed_m_s"), "{:.3f}")
        if r.get("session_peak_speed_m_s") is not None:
            speed += f" ({r['session_peak_speed_m_s']:.3f})"
        lines.append(
            f"| {r['fault']} | {_cell(r.get('hold_needed'))} | {hold} | {force} | {speed} | "
            f"{_cell(r.get('recovered'))} | {_cell(r.get('demonstration_finished'))} | "
            f"{_cell(r.get('episodes_lost'))} | "
            f"{'PASS' if r['passed'] else 'FAIL'} |"
        )
    lines.append("")
    for r in report["rows"]:
        lines += [f"## {r['fault']}", ""]
        if r.get("injected"):
            lines.append(f"- injected: {r['injected']}")
        if r.get("hold_why"):
            lines.append(f"- hold {'needed' if r.get('hold_needed') else 'not needed'}: "
                         f"{r['hold_why']}")
        if r.get("recovery"):
            rec = r["recovery"]
            lines.append(
                f"- recovery (slave time): following the master at {_cell(rec['engaged_at_s'])} "
                "s, largest reference step "
                f"{rec['max_ref_step_mm']} mm/tick, drawer {rec['drawer_at_engage_mm']} → "
                f"{rec['drawer_max_after_mm']} mm"
            )
        if r.get("master_link_down_ms") is not None:
            lines.append(f"- master showed the link down (renders no force) after "
                         f"{r['master_link_down_ms']} ms")
        if r.get("episodes") is not None:
            eps = ", ".join(f"{e['episode_id']} {e['status']} ({e['rows']} rows)"
                            for e in r["episodes"])
            lines.append(f"- episodes: {eps}; verified against the slave's signals: "
                         f"{r.get('episodes_verified_against_signals')}")
        if r.get("interrupted_episode"):
            i = r["interrupted_episode"]
            lines.append(f"- interrupted episode {i['episode_id']}: {i['status']}, "
                         f"{i['rows']} rows, lost {_cell(i['lost_s'])} s before the kill")
        holds = [e for e in r.get("events", []) if e.get("hold_needed")]
        if holds:
            lines.append("- holds: " + ", ".join(
                f"{_cell(e.get('gap_ms'), '{:.0f}')} ms gap → hold after "
                f"{_cell(e.get('time_to_hold_ms'), '{:.0f}')} ms" for e in holds))
        loops = [(side, r.get(f"{side}_loop")) for side in ("slave", "master")]
        shown = [
            f"{side} on time {lp['on_time_pct']} %, max {lp['max_late_ms']} ms late, "
            f"{lp['overruns']} overruns"
            for side, lp in loops
            if lp
        ]
        if shown:
            lines.append("- loops: " + "; ".join(shown))
        if r.get("logged"):
            lines.append("- logged: " + ", ".join(f"{k} {v}" for k, v in r["logged"].items()))
        if r.get("failures"):
            lines.append("- **failed**: " + "; ".join(r["failures"]))
        lines.append(f"- wall time {r.get('wall_s')} s")
        lines.append("")
    lines.append(f"Total wall time {report['wall_s']} s.")
    return "\n".join(lines) + "\n"


def figure(path: Path, fault: FaultName, session: LiveSession, row: dict[str, Any]) -> None:
    """The slave's drawer, reference speed, force and hold over the run (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = [session.result(label) for label in session.side_labels() if label.startswith("slave")]
    shown = [r for r in runs if r.signals is not None]
    if not shown:
        return
    fig, axes = plt.subplots(len(shown), 1, figsize=(9, 3.2 * len(shown)), squeeze=False)
    for ax, run in zip(axes[:, 0], shown, strict=True):
        s = run.signals
        assert s is not None
        t = s["time_s"]
        ax.plot(t, 1e3 * s["drawer_m"], label="drawer [mm]")
        ax.plot(t, 1e3 * s["sd_m_s"], label="grip speed [mm/s]", lw=0.7)
        ax.plot(t, s["force_n"], label="force [N]", lw=0.7)
        ax.fill_between(t, 0, 250, where=s["hold"] == 1.0, color="grey", alpha=0.25,
                        label="safe hold")
        ax.set_xlabel("slave sim time [s]")
        ax.set_title(f"{fault}: {run.label}")
        ax.legend(loc="upper left", fontsize=7)
    fig.suptitle(f"{fault}: {'passed' if row['passed'] else 'FAILED'}")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
