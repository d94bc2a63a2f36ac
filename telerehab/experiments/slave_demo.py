"""The slave-side demonstration: the SIA5F opens the drawer under TMKT and yields under RMKT.

Until the full teach → learn → imitate session exists this is what ``telerehab demo`` runs: it
writes ``report.json``, ``report.md`` and the trajectory (``tmkt_run.npz``) to a run folder.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from telerehab import __version__
from telerehab.config.slave import SlaveConfig
from telerehab.experiments import slave_checks as checks


def run_slave_demo(out_dir: Path, seed: int = 0) -> dict[str, Any]:
    """Run the demonstration and write its report.

    Args:
        out_dir: run folder (created).
        seed: recorded in the report (these scripted runs draw no random numbers).

    Returns:
        The report as written to ``report.json``.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    cfg = SlaveConfig(seed=seed)
    profile = checks.trapezoid_profile()
    run = checks.run_tmkt(cfg, profile, 5.0)
    part = run.time_s < 3.5
    tmkt = {
        "final_drawer_mm": 1e3 * float(run.drawer_m[-1]),
        "drawer_travel_mm": 250.0,
        "rms_velocity_error_pct": 100
        * checks.rms(run.velocity_m_s[part] - run.velocity_cmd_m_s[part])
        / float(np.abs(run.velocity_cmd_m_s).max()),
        "peak_force_n": float(np.abs(run.force_n).max()),
        "limit_episodes": run.limit_episodes,
    }
    np.savez(
        out_dir / "tmkt_run.npz",
        time_s=run.time_s,
        velocity_m_s=run.velocity_m_s,
        velocity_cmd_m_s=run.velocity_cmd_m_s,
        force_n=run.force_n,
        drawer_m=run.drawer_m,
    )
    report: dict[str, Any] = {
        "software_version": __version__,
        "seed": seed,
        "tmkt": tmkt,
        "rmkt": checks.rmkt_step_response(),
        "tde": checks.tde_vs_model(),
    }
    (out_dir / "report.json").write_text(json.dumps(report, indent=2, sort_keys=True))
    (out_dir / "report.md").write_text(_markdown(report))
    return report


def _markdown(r: dict[str, Any]) -> str:
    t, k, d = r["tmkt"], r["rmkt"], r["tde"]
    return "\n".join([
        "# telerehab slave demonstration",
        "",
        f"software {r['software_version']}, seed {r['seed']}",
        "",
        "## TMKT: scripted velocity ramp opening the drawer (friction and patient spring on)",
        "",
        "| figure | value |",
        "|---|---|",
        f"| final drawer opening | {t['final_drawer_mm']:.1f} mm "
        f"of {t['drawer_travel_mm']:.0f} mm |",
        f"| RMS velocity error | {t['rms_velocity_error_pct']:.2f} % of peak |",
        f"| peak interaction force | {t['peak_force_n']:.1f} N |",
        "",
        "## RMKT: 20 N push along the drawer axis, drawer detached (M_d 2 kg, B_d 20, K_d 600)",
        "",
        "| figure | measured | target |",
        "|---|---|---|",
        f"| steady displacement | {1e3 * k['steady_displacement_m']:.2f} mm "
        f"| {1e3 * k['expected_displacement_m']:.2f} mm |",
        f"| rise time 10–90 % | {1e3 * k['rise_time_s']:.0f} ms "
        f"| {1e3 * k['expected_rise_time_s']:.0f} ms |",
        f"| overshoot | {100 * k['overshoot']:.1f} % | {100 * k['expected_overshoot']:.1f} % |",
        f"| off-axis drift | {1e3 * k['max_off_axis_m']:.2f} mm | ≤ 2 mm |",
        f"| orientation drift | {k['max_rotation_deg']:.2f}° | ≤ 1° |",
        "",
        "## TDE against the model (masses and inertias +30 %, no friction in the model)",
        "",
        f"RMS tracking error with TDE {1e3 * d['tde_rms_error_m']:.2f} mm, "
        f"with the model instead {1e3 * d['no_tde_rms_error_m']:.2f} mm.",
        "",
    ])
