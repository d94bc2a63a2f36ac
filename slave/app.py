"""The patient-side program: config → Zenoh → loop in safe hold until a master comes → report."""

from __future__ import annotations

import argparse
import logging
import threading
from collections.abc import Sequence
from pathlib import Path

from telerehab.config.slave import SlaveConfig, load_slave_config
from telerehab.data import Dataset
from telerehab.process import (
    ProcessReport,
    program_main,
    run_side,
    save_side,
    tick_budget,
)
from telerehab.robot.bounds import check_tde_bound
from telerehab.robot.recording import RecordingSlave, SessionRecorder
from telerehab.robot.side import SlaveSide
from telerehab.side_options import add_link_options, add_rerun_options, apply_overrides
from telerehab.viz.spec import SinkSpec

_LOG = logging.getLogger(__name__)


def run_slave(
    cfg: SlaveConfig,
    *,
    duration_s: float | None,
    out_dir: Path | None,
    stop: threading.Event,
    participant: int = 0,
    rerun: SinkSpec | None = None,
    rerun_bind: str = "127.0.0.1",
    record_dir: Path | None = None,
) -> ProcessReport:
    """Run the slave until its duration ends or ``stop`` is set; save its signals.

    Args:
        cfg: the slave's config.
        duration_s: simulated duration [s]; None runs until stopped.
        out_dir: where to write ``slave.npz`` and ``slave_stats.json``; None writes nothing.
        stop: set to end the run cleanly.
        participant: the participant number written in the episodes it records.
        rerun: where to stream the side live (None or ``off``: nowhere).
        rerun_bind: the address ``serve`` listens on.
        record_dir: a dataset folder, created if missing and recovered if a killed slave left
            an episode in it: every master's demonstration becomes an episode.

    Returns:
        The report.

    Raises:
        CertificateError: the secure link's files are wrong for this side (nothing started).
    """
    period_s = cfg.sim.timestep_s
    n_ticks, capacity = tick_budget(duration_s, period_s)
    side = SlaveSide(cfg, realtime=cfg.clock.mode == "realtime", capacity_ticks=capacity)
    recorder: SessionRecorder | None = None
    repairs: tuple[str, ...] = ()
    if record_dir is not None:
        dataset = Dataset.create(record_dir, exist_ok=True)  # recovers a killed slave's episode
        repairs = dataset.repairs
        for repair in repairs:
            _LOG.warning("slave: dataset %s: %s", record_dir, repair)
        recorder = SessionRecorder(dataset, cfg, participant=participant)
        _LOG.info("slave: recording every demonstration into %s", record_dir)
    live = None
    if rerun is not None and rerun.enabled:
        from telerehab.viz.live import LiveStream, slave_source

        live = LiveStream(rerun, session_id=cfg.link.session_id, label="slave", bind=rerun_bind)
    try:
        result, lost = run_side(
            "slave", side if recorder is None else RecordingSlave(side, recorder),
            link=cfg.link, clock=cfg.clock, period_s=period_s, seed=cfg.seed, n_ticks=n_ticks,
            stop=stop, live=live,
            live_source=(lambda port: slave_source(side, cfg, cfg.clock.mode, lambda: port.lost))
            if live is not None else None,
        )
    finally:
        if live is not None:
            live.close()
        if recorder is not None:
            recorder.close()
    report = ProcessReport(
        role="slave", session_id=cfg.link.session_id, clock=cfg.clock.mode, loop=result,
        link=side.stats(), sent_lost=lost, holds=side.holds,
        recorded=tuple(i.episode_id for i in recorder.finished) if recorder else (),
        record_errors=tuple(recorder.errors) if recorder else (),
        record_repairs=repairs,
    )
    if out_dir is not None:
        save_side(out_dir, report, side.table, seed=cfg.seed, period_s=period_s, config=cfg,
                  extra_stats={"hold_events": side.hold_events})
    return report


def build_parser() -> argparse.ArgumentParser:
    """The slave program's options."""
    parser = argparse.ArgumentParser(prog="python -m slave", description=__doc__)
    parser.add_argument("-v", "--verbose", action="store_true", help="log at INFO level")
    parser.add_argument("--config", help="slave TOML (default: built-in defaults)")
    add_link_options(parser)
    add_rerun_options(parser)
    parser.add_argument("--record", default=None, metavar="DATASET",
                        help="record every master's demonstration as an episode of this dataset "
                             "(made if missing; a killed slave's episode is recovered at the "
                             "next start)")
    parser.add_argument("--participant", type=int, default=0,
                        help="participant number written in the recorded episodes")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the slave program; a project error exits 2 with one line."""
    args = build_parser().parse_args(argv)

    def run(stop: threading.Event) -> ProcessReport:
        from telerehab.viz import parse_sink_spec

        cfg = load_slave_config(args.config) if args.config else SlaveConfig()
        check_tde_bound(cfg, args.config or "built-in slave config")  # names the file
        return run_slave(
            apply_overrides(cfg, args), duration_s=args.duration_s,
            out_dir=Path(args.out) if args.out else None, stop=stop,
            participant=args.participant, rerun=parse_sink_spec(args.rerun),
            rerun_bind=args.rerun_bind,
            record_dir=Path(args.record) if args.record else None,
        )

    return program_main(args.verbose, run)
