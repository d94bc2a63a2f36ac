"""The ``telerehab`` command: one entry point, one subcommand per job."""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from telerehab import __version__
from telerehab.errors import TelerehabError

log = logging.getLogger("telerehab")


def _cmd_demo(args: argparse.Namespace) -> int:
    from telerehab.experiments.slave_demo import run_slave_demo

    out = Path(args.out) if args.out else Path("runs") / time.strftime("demo-%Y%m%d-%H%M%S")
    report = run_slave_demo(out, seed=args.seed)
    print(f"drawer opened to {report['tmkt']['final_drawer_mm']:.1f} mm "
          f"of {report['tmkt']['drawer_travel_mm']:.0f} mm; "
          f"RMS velocity error {report['tmkt']['rms_velocity_error_pct']:.2f} % of peak; "
          f"peak force {report['tmkt']['peak_force_n']:.1f} N")
    print(f"RMKT 20 N push: {1e3 * report['rmkt']['steady_displacement_m']:.2f} mm "
          f"(target {1e3 * report['rmkt']['expected_displacement_m']:.2f} mm)")
    print(f"report: {out / 'report.md'}  ({out / 'report.json'})")
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    result: dict[str, Any]
    if args.what == "slave":
        from telerehab.experiments.slave_bench import run_slave_bench

        result = run_slave_bench(duration_s=args.duration_s)
    elif args.what == "gmr":
        from telerehab.learning.bench import run_gmr_bench

        result = run_gmr_bench()
    else:  # pragma: no cover - argparse restricts the choices
        raise AssertionError(args.what)
    if args.json:
        for key, value in result.items():
            if not isinstance(value, dict):
                print(f"{key}: {value}")
        print(json.dumps(result, sort_keys=True))
    else:
        print(json.dumps(result, indent=2, sort_keys=True))
    return 0


def _cmd_config_check(args: argparse.Namespace) -> int:
    from telerehab.config.slave import load_slave_config

    cfg = load_slave_config(args.path)
    print(f"{args.path}: ok (mode {cfg.controller.mode}, scene {cfg.sim.scene})")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every subcommand."""
    parser = argparse.ArgumentParser(prog="telerehab", description=__doc__)
    parser.add_argument("--version", action="version", version=f"telerehab {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="log at INFO level")
    sub = parser.add_subparsers(dest="command", required=True)

    demo = sub.add_parser("demo", help="a full session on the embedded simulated default")
    demo.add_argument("--out", help="run folder (default runs/demo-<time>)")
    demo.add_argument("--seed", type=int, default=0)
    demo.set_defaults(func=_cmd_demo)

    bench = sub.add_parser("bench", help="benchmarks that print their figures")
    bench.add_argument("what", choices=["slave", "gmr"])
    bench.add_argument("--json", action="store_true", help="last line: one JSON object")
    bench.add_argument("--duration-s", type=float, default=10.0,
                       help="simulated seconds to time (slave)")
    bench.set_defaults(func=_cmd_bench)

    config = sub.add_parser("config", help="configuration files")
    config_sub = config.add_subparsers(dest="config_command", required=True)
    check = config_sub.add_parser("check", help="validate a slave config file")
    check.add_argument("path")
    check.set_defaults(func=_cmd_config_check)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; exit non-zero with one clear line on a project error."""
    args = build_parser().parse_args(argv)
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.ERROR,
        format="%(levelname)s %(name)s: %(message)s",
    )
    try:
        code: int = args.func(args)
    except TelerehabError as exc:
        print(f"telerehab: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("telerehab: interrupted", file=sys.stderr)
        return 130
    return code


if __name__ == "__main__":
    sys.exit(main())
