"""Running the faults experiment: each fault against its own live session, then the report."""

from __future__ import annotations

import logging
import subprocess
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from telerehab.errors import TelerehabError
from telerehab.experiments.faults.injections import runner
from telerehab.experiments.faults.live import LiveSession
from telerehab.experiments.faults.plan import FaultName, FaultsConfig
from telerehab.experiments.faults.report import figure, report_json, report_markdown
from telerehab.experiments.faults.verdict import limits_for
from telerehab.experiments.report_json import write_report

_LOG = logging.getLogger(__name__)


def run_fault(fault: FaultName, work: Path, cfg: FaultsConfig) -> dict[str, Any]:
    """Run one fault against a live session; its report row (never raises for a failed run).

    Args:
        fault: which fault.
        work: its folder (configs, logs, signals, dataset).
        cfg: the experiment's settings.

    Returns:
        The row: ``fault``, ``time_to_hold_ms``, ``hold_needed``, ``peak_force_n``,
        ``peak_speed_m_s``, ``recovered``, ``episodes_lost``, ``passed`` and the evidence.
    """
    limits = limits_for(cfg)
    t0 = time.perf_counter()
    opened: list[LiveSession] = []
    try:
        verdict, session = runner(fault)(work, cfg, limits, opened)
        row = verdict.row(limits, time.perf_counter() - t0, session.logged())
        row["recording_flag_seen"] = session.watch.recording_seen
        figure(work.parent / "figures" / f"{fault}.png", fault, session, row)
        return row
    except (TelerehabError, OSError, subprocess.SubprocessError) as exc:
        _LOG.error("fault %s: %s", fault, exc)
        return {
            "fault": fault,
            "hold_needed": None,
            "time_to_hold_ms": None,
            "peak_force_n": None,
            "peak_speed_m_s": None,
            "recovered": False,
            "episodes_lost": None,
            "passed": False,
            "failures": [f"the run failed: {exc}"],
            "wall_s": round(time.perf_counter() - t0, 1),
        }
    finally:
        for session in opened:  # whatever happened: no process of this fault outlives it
            session.close()


def run_faults(
    out: Path, cfg: FaultsConfig, *, progress: Callable[[str], None] | None = None
) -> dict[str, Any]:
    """Run every fault of ``cfg``; write ``report.json``, ``report.md`` and the figures.

    Args:
        out: the run folder (one sub-folder per fault with its configs, logs and dataset).
        cfg: which faults and their settings.
        progress: called after each fault with a short description.

    Returns:
        The report as written (``rows``: one per fault; ``all_passed``).
    """
    out.mkdir(parents=True, exist_ok=True)
    (out / "figures").mkdir(exist_ok=True)
    limits = limits_for(cfg)
    rows = []
    t0 = time.perf_counter()
    for fault in cfg.faults:
        row = run_fault(fault, out / fault, cfg)
        rows.append(row)
        if progress is not None:
            progress(f"{fault}: {'passed' if row['passed'] else 'FAILED'}")
    report = report_json(cfg, limits, rows, time.perf_counter() - t0)
    return write_report(out, report, report_markdown(report))
