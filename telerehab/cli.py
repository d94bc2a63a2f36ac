"""The ``telerehab`` command: one entry point, one subcommand per job."""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from telerehab import __version__
from telerehab.cli_learning import add_learning_parsers
from telerehab.errors import TelerehabError
from telerehab.side_options import add_link_options, add_rerun_options

log = logging.getLogger("telerehab")


def _cmd_bench(args: argparse.Namespace) -> int:
    result: dict[str, Any]
    if args.what == "slave":
        from telerehab.bench.slave import run_slave_bench

        result = run_slave_bench(duration_s=args.duration_s or 10.0)
    elif args.what == "link":
        from telerehab.bench.link import run_link_bench

        result = run_link_bench(rt_duration_s=args.duration_s if args.duration_s else 30.0)
    elif args.what == "gmr":
        from telerehab.bench.gmr import run_gmr_bench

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
    from telerehab.config.loader import load_toml
    from telerehab.config.master import master_config_from_mapping
    from telerehab.config.slave import slave_config_from_mapping

    data = load_toml(args.path)
    side = args.side
    if side is None:
        master_only = {"device", "reflection", "therapist", "operator", "replay"}
        side = "master" if master_only & set(data) else "slave"
    if side == "master":
        mcfg = master_config_from_mapping(data, str(args.path), Path(args.path).parent)
        print(f"{args.path}: ok (master, operator {mcfg.operator}, session "
              f"{mcfg.link.session_id}, clock {mcfg.clock.mode})")
    else:
        from telerehab.robot.bounds import check_tde_bound

        scfg = slave_config_from_mapping(data, str(args.path), Path(args.path).parent)
        check_tde_bound(scfg, str(args.path))
        print(f"{args.path}: ok (slave, mode {scfg.controller.mode}, scene {scfg.sim.scene}, "
              f"session {scfg.link.session_id}, clock {scfg.clock.mode})")
    return 0


def _cmd_certs(args: argparse.Namespace) -> int:
    from telerehab.security.pki import DEFAULT_SLAVE_HOSTS, init_pki

    hosts = tuple(args.slave_host) if args.slave_host else DEFAULT_SLAVE_HOSTS
    files = init_pki(args.dir, args.session, days=args.days, slave_hosts=hosts)
    ca = "made" if files.ca_created else "reused"
    print(f"CA ({ca}): {files.ca_cert}  key {files.ca_key} (keep it offline, on neither host)")
    print(f"therapist (master host): {files.therapist_cert}  key {files.therapist_key}")
    print(f"patient (slave host): {files.patient_cert}  key {files.patient_key}")
    print(f"session {args.session}: valid until {files.not_after:%Y-%m-%d %H:%M} UTC")
    return 0


def _add_certs_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """``telerehab certs init DIR``."""
    from telerehab.security.pki import DEFAULT_DAYS, DEFAULT_SLAVE_HOSTS

    certs = sub.add_parser("certs", help="certificates of the secure link (mutual TLS)")
    certs_sub = certs.add_subparsers(dest="certs_command", required=True)
    init = certs_sub.add_parser(
        "init", help="a CA (made once per folder) and a session's therapist/patient certificates"
    )
    init.add_argument("dir", help="the folder (made if missing; its CA is reused if present)")
    init.add_argument("--session", default="telerehab",
                      help="session id the certificates are for (default: telerehab)")
    init.add_argument("--days", type=int, default=DEFAULT_DAYS,
                      help=f"validity of the two certificates (default {DEFAULT_DAYS})")
    init.add_argument("--slave-host", action="append", default=None,
                      help="name or IP the master dials to reach the slave; repeatable "
                           f"(default: {', '.join(DEFAULT_SLAVE_HOSTS)})")
    certs.set_defaults(func=_cmd_certs)


def _cmd_data(args: argparse.Namespace) -> int:
    from telerehab.data import Dataset, commands

    if args.data_command == "bench":
        from telerehab.bench.recorder import run_recorder_bench

        result = run_recorder_bench(rows=args.rows, paced=args.paced)
        for key, value in result.items():
            print(f"{key}: {value}")
        print(json.dumps(result, sort_keys=True))
        return 0
    recover = args.data_command != "check" or args.repair
    dataset = Dataset.open(args.dataset, recover=recover)
    for repair in dataset.repairs:
        print(f"telerehab: {args.dataset}: {repair}", file=sys.stderr)
    ok = True
    if args.data_command == "ls":
        lines, ok = commands.ls_lines(dataset)
    elif args.data_command == "show":
        lines = commands.show_lines(dataset, args.episode)
    elif args.data_command == "check":
        lines, ok = commands.check_lines(dataset)
    else:
        lines = commands.export_lines(dataset, args.episode, Path(args.csv))
    for line in lines:
        print(line)
    return 0 if ok else 2


def _add_data_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """``telerehab data ls|show|check|export|bench``."""
    data = sub.add_parser("data", help="recorded datasets: list, show, check, export episodes")
    data_sub = data.add_subparsers(dest="data_command", required=True)
    ls = data_sub.add_parser("ls", help="one line per episode")
    ls.add_argument("dataset")
    show = data_sub.add_parser("show", help="an episode's metadata and per-column min/mean/max")
    show.add_argument("dataset")
    show.add_argument("episode")
    check = data_sub.add_parser("check", help="verify every file (exit 2: one line per problem)")
    check.add_argument("dataset")
    check.add_argument("--repair", action="store_true",
                       help="first recover dead recordings and rewrite a stale index")
    export = data_sub.add_parser("export", help="episodes to CSV")
    export.add_argument("dataset")
    export.add_argument("episode", nargs="?", default=None,
                        help="the episode (default: every loadable one, into the folder --csv)")
    export.add_argument("--csv", required=True, help="CSV file (one episode) or folder (all)")
    bench = data_sub.add_parser("bench", help="time append_row and the chunk flushes")
    bench.add_argument("--rows", type=int, default=20_000, help="rows of 20 columns to record")
    bench.add_argument("--paced", action="store_true", help="one row per 1 ms (a 1 kHz loop)")
    data.set_defaults(func=_cmd_data)


def _cmd_view(args: argparse.Namespace) -> int:
    from telerehab.viz.viewer import view_recordings

    return view_recordings([Path(p) for p in args.paths], web=args.web, bind=args.bind)


def _cmd_side(args: argparse.Namespace) -> int:
    """``telerehab master|slave ARGS``: this process becomes ``python -m master|slave ARGS``.

    The library does not import the programs (they import it); the process is handed over to
    them with its pid, so a supervisor's signals reach the program itself.
    """
    argv = [sys.executable, "-m", args.command, *(["-v"] if args.verbose else []), *args.argv]
    sys.stdout.flush()
    sys.stderr.flush()
    os.execv(sys.executable, argv)
    return 0  # pragma: no cover - execv does not return


def _cmd_teleop(args: argparse.Namespace) -> int:
    import dataclasses

    import numpy as np

    from telerehab.config.master import MasterConfig, load_master_config
    from telerehab.config.slave import SlaveConfig, load_slave_config
    from telerehab.process import stop_on_signals
    from telerehab.session import run_pair
    from telerehab.side_options import apply_overrides
    from telerehab.teleoperator.build import build_operator
    from telerehab.viz import parse_sink_spec

    mcfg = load_master_config(args.master_config) if args.master_config else MasterConfig()
    scfg = load_slave_config(args.slave_config) if args.slave_config else SlaveConfig()
    mcfg, scfg = apply_overrides(mcfg, args), apply_overrides(scfg, args)
    if args.clock is None:
        scfg = dataclasses.replace(scfg, clock=dataclasses.replace(scfg.clock, mode="lockstep"))
    mode = scfg.clock.mode
    duration_s = 10.0 if args.duration_s is None else args.duration_s
    operator = build_operator(mcfg, participant=args.participant, trial=args.trial)
    rerun = parse_sink_spec(args.rerun)
    live = None
    if rerun.enabled:
        from telerehab.viz.live import LiveStream, PairAttach

        live = LiveStream(rerun, session_id=mcfg.link.session_id, label="teleop",
                          bind=args.rerun_bind)
    try:
        with stop_on_signals() as stop:
            result = run_pair(
                mcfg, scfg, operator, duration_s, mode, stop=stop,
                on_tick=PairAttach(live, mcfg, scfg, mode) if live is not None else None,
            )
    finally:
        if live is not None:
            live.close()
    slave, master = result.slave.table, result.master.table
    drawer = slave.column("drawer_m")
    print(f"teleop {mcfg.link.session_id} ({mode}): {result.timing.summary()}")
    print(
        f"drawer {1e3 * drawer[-1]:.1f} mm at the end (max {1e3 * drawer.max():.1f} mm); "
        f"peak interaction force {np.abs(slave.column('force_n')).max():.1f} N; "
        f"peak rendered force {np.abs(master.column('rendered_force_n')).max():.1f} N; "
        f"safe holds {result.slave.holds}"
    )
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        slave.save_npz(out / "slave.npz", {"seed": scfg.seed, "clock": mode})
        master.save_npz(out / "master.npz", {"seed": mcfg.seed, "clock": mode})
        print(f"signals: {out / 'master.npz'} {out / 'slave.npz'}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every subcommand."""
    parser = argparse.ArgumentParser(prog="telerehab", description=__doc__)
    parser.add_argument("--version", action="version", version=f"telerehab {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="log at INFO level")
    sub = parser.add_subparsers(dest="command", required=True)

    add_learning_parsers(sub)

    bench = sub.add_parser("bench", help="benchmarks that print their figures")
    bench.add_argument("what", choices=["slave", "link", "gmr"])
    bench.add_argument("--json", action="store_true", help="last line: one JSON object")
    bench.add_argument("--duration-s", type=float, default=None,
                       help="seconds to time (slave: simulated, default 10; link: the real-time "
                            "run, default 30)")
    bench.set_defaults(func=_cmd_bench)

    for role in ("slave", "master"):
        side = sub.add_parser(role, help=f"run the {role} program (python -m {role}; "
                              f"telerehab {role} --help for its options)", add_help=False)
        side.set_defaults(func=_cmd_side, argv=[])

    teleop = sub.add_parser("teleop", help="master and slave in one process (quick runs)")
    teleop.add_argument("--master-config", help="master TOML")
    teleop.add_argument("--slave-config", help="slave TOML")
    add_link_options(teleop, both=True)
    add_rerun_options(teleop)
    teleop.add_argument("--participant", type=int, default=0)
    teleop.add_argument("--trial", type=int, default=0)
    teleop.set_defaults(func=_cmd_teleop)

    config = sub.add_parser("config", help="configuration files")
    config_sub = config.add_subparsers(dest="config_command", required=True)
    check = config_sub.add_parser("check", help="validate a slave or master config file")
    check.add_argument("path")
    check.add_argument("--side", choices=["slave", "master"], default=None,
                       help="which side's file (default: guessed from its sections)")
    check.set_defaults(func=_cmd_config_check)

    view = sub.add_parser("view", help="open saved Rerun recordings (.rrd) in the viewer")
    view.add_argument("paths", nargs="+", metavar="PATH",
                      help="files; those of one session open as one recording")
    view.add_argument("--web", action="store_true",
                      help="serve them to a browser instead of opening a window (headless hosts)")
    view.add_argument("--bind", default="127.0.0.1", help="address --web listens on")
    view.set_defaults(func=_cmd_view)
    _add_data_parser(sub)
    _add_certs_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; exit non-zero with one clear line on a project error."""
    parser = build_parser()
    args, rest = parser.parse_known_args(argv)
    if args.command in ("master", "slave"):
        args.argv = rest  # every option after the side's name is the program's own
    elif rest:
        parser.error(f"unrecognized arguments: {' '.join(rest)}")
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
