"""The therapist-side program: config → Zenoh → handshake → loop → clean close → report."""

from __future__ import annotations

import argparse
import threading
from collections.abc import Sequence
from pathlib import Path

from telerehab.config.master import MasterConfig, load_master_config
from telerehab.process import (
    ProcessReport,
    program_main,
    run_side,
    save_side,
    tick_budget,
)
from telerehab.side_options import add_link_options, add_rerun_options, apply_overrides
from telerehab.teleoperator.build import build_operator
from telerehab.teleoperator.side import MasterSide
from telerehab.viz.spec import SinkSpec


def run_master(
    cfg: MasterConfig,
    *,
    duration_s: float | None,
    out_dir: Path | None,
    stop: threading.Event,
    participant: int = 0,
    trial: int = 0,
    rerun: SinkSpec | None = None,
    rerun_bind: str = "127.0.0.1",
) -> ProcessReport:
    """Run the master until its duration ends or ``stop`` is set; save its signals.

    Args:
        cfg: the master's config.
        duration_s: simulated duration [s]; None runs until stopped.
        out_dir: where to write ``master.npz`` and ``master_stats.json``; None writes nothing.
        stop: set to end the run cleanly.
        participant: which simulated participant.
        trial: which trial.
        rerun: where to stream the side live (None or ``off``: nowhere).
        rerun_bind: the address ``serve`` listens on.

    Returns:
        The report.

    Raises:
        CertificateError: the secure link's files are wrong for this side (nothing started).
    """
    n_ticks, capacity = tick_budget(duration_s, cfg.timestep_s)
    operator = build_operator(cfg, participant=participant, trial=trial)
    side = MasterSide(cfg, operator, realtime=cfg.clock.mode == "realtime",
                      capacity_ticks=capacity)
    live = None
    if rerun is not None and rerun.enabled:
        from telerehab.viz.live import LiveStream, master_source

        live = LiveStream(rerun, session_id=cfg.link.session_id, label="master", bind=rerun_bind)
    try:
        result, lost = run_side(
            "master", side, link=cfg.link, clock=cfg.clock, period_s=cfg.timestep_s,
            seed=cfg.seed, n_ticks=n_ticks, stop=stop, live=live,
            live_source=(lambda port: master_source(side, cfg, cfg.clock.mode, lambda: port.lost))
            if live is not None else None,
        )
    finally:
        if live is not None:
            live.close()
    report = ProcessReport(role="master", session_id=cfg.link.session_id, clock=cfg.clock.mode,
                           loop=result, link=side.stats(), sent_lost=lost, holds=0)
    if out_dir is not None:
        save_side(out_dir, report, side.table, seed=cfg.seed, period_s=cfg.timestep_s, config=cfg)
    return report


def build_parser() -> argparse.ArgumentParser:
    """The master program's options."""
    parser = argparse.ArgumentParser(prog="python -m master", description=__doc__)
    parser.add_argument("-v", "--verbose", action="store_true", help="log at INFO level")
    parser.add_argument("--config", help="master TOML (default: built-in defaults)")
    add_link_options(parser)
    add_rerun_options(parser)
    parser.add_argument("--participant", type=int, default=0, help="simulated participant number")
    parser.add_argument("--trial", type=int, default=0, help="trial number")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the master program; a project error exits 2 with one line."""
    args = build_parser().parse_args(argv)

    def run(stop: threading.Event) -> ProcessReport:
        from telerehab.viz import parse_sink_spec

        cfg = load_master_config(args.config) if args.config else MasterConfig()
        return run_master(
            apply_overrides(cfg, args), duration_s=args.duration_s,
            out_dir=Path(args.out) if args.out else None, stop=stop,
            participant=args.participant, trial=args.trial,
            rerun=parse_sink_spec(args.rerun), rerun_bind=args.rerun_bind,
        )

    return program_main(args.verbose, run)
