"""Command-line options shared by the two side programs and ``telerehab teleop``."""

from __future__ import annotations

import argparse
import dataclasses
from typing import Any

from telerehab.config.link import with_overrides
from telerehab.errors import TelerehabError


def add_link_options(parser: argparse.ArgumentParser, *, both: bool = False) -> None:
    """The options that override a side's config for one run."""
    where = "both directions" if both else "this side's outgoing direction"
    parser.add_argument("--session", help="session id (overrides link.session_id)")
    parser.add_argument("--duration-s", type=float, default=None,
                        help="simulated seconds to run (default: until Ctrl-C; teleop: 10)")
    parser.add_argument("--clock", choices=["realtime", "lockstep"], default=None,
                        help="overrides clock.mode")
    parser.add_argument("--delay-ms", type=float, default=None, help=f"fixed delay on {where}")
    parser.add_argument("--jitter-ms", type=float, default=None, help=f"jitter on {where}")
    parser.add_argument("--loss", type=float, default=None,
                        help=f"Bernoulli loss probability in [0, 1] on {where}")
    parser.add_argument("--seed", type=int, default=None, help="overrides seed")
    parser.add_argument("--out", default=None, help="folder for the signals and statistics")


def add_rerun_options(parser: argparse.ArgumentParser) -> None:
    """``--rerun`` and ``--rerun-bind`` (see the README's "Visualisation (Rerun)")."""
    from telerehab.viz import SPEC_CHOICES

    parser.add_argument("--rerun", default="off", metavar="SPEC",
                        help=f"stream to Rerun: {SPEC_CHOICES}; default off")
    parser.add_argument("--rerun-bind", default="127.0.0.1", metavar="ADDR",
                        help="address --rerun serve listens on (default 127.0.0.1; 0.0.0.0 "
                             "exposes the session's data to the network)")


def apply_overrides(cfg: Any, args: argparse.Namespace) -> Any:
    """A side's config with the command-line overrides applied (validated)."""
    link = with_overrides(
        cfg.link,
        session_id=args.session,
        delay_ms=args.delay_ms,
        jitter_ms=args.jitter_ms,
        loss=args.loss,
    )
    changes: dict[str, Any] = {"link": link}
    if args.clock is not None:
        changes["clock"] = dataclasses.replace(cfg.clock, mode=args.clock)
    if args.seed is not None:
        changes["seed"] = args.seed
    try:
        return dataclasses.replace(cfg, **changes)
    except TelerehabError as exc:
        raise type(exc)(f"command line: {exc}") from None
