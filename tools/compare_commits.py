"""Side by side against an older commit: byte-identical experiment reports and bench ratios.

    python tools/compare_commits.py --base a1054b6 --out /tmp/cmp
    python tools/compare_commits.py --base-dir /work/baseline --out /tmp/cmp --rounds 2

Runs the same commands with this checkout's ``telerehab`` and with the base commit's (a git
worktree of ``--base`` with its own venv, made under ``--out`` unless ``--base-dir`` names a
checkout that has one), then prints:

- for ``experiment modality --participants 2 --trials 3 --seed 0`` and ``experiment delay-sweep
  --delays-ms 0,50 --trials 1 --seed 0``: whether the two ``report.json`` are identical byte for
  byte (their SHA-256), and the first differing key if not;
- for ``bench link --json`` and ``bench slave --json``: every numeric figure of both, and the
  ratio new / base of each, the two commands interleaved ``--rounds`` times so that the
  machine's load falls on both alike (the median over the rounds is compared).

Exit code 1 if a report differs or a ``--watch`` figure is more than ``--tolerance`` away.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
EXPERIMENTS = {
    "modality": ["experiment", "modality", "--participants", "2", "--trials", "3", "--seed", "0"],
    "delay-sweep": ["experiment", "delay-sweep", "--delays-ms", "0,50", "--trials", "1", "--seed",
                    "0"],
}
BENCHES = {"link": ["bench", "link", "--json"], "slave": ["bench", "slave", "--json"]}
WATCH = (
    "slave.tick_us_median", "slave.realtime_factor", "link.lockstep_inproc_rtf",
    "link.lockstep_zenoh_rtf", "link.rtt_link_median_us", "link.rt_on_time_pct_master",
    "link.rt_on_time_pct_slave",
)
"""Figures that must stay within the tolerance: the loops' speed, the link's round trip and the
real-time on-time shares."""


def _run(cmd: list[str], cwd: Path, log: Path) -> str:
    t0 = time.monotonic()
    proc = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, check=False)
    log.write_text(proc.stdout + proc.stderr)
    print(f"  {' '.join(cmd[1:])} in {cwd}: exit {proc.returncode}, {time.monotonic() - t0:.0f} s",
          flush=True)
    if proc.returncode != 0:
        raise SystemExit(f"compare_commits: {cmd} failed in {cwd}; see {log}")
    return proc.stdout


def _base_checkout(args: argparse.Namespace, out: Path) -> Path:
    if args.base_dir:
        return Path(args.base_dir).resolve()
    base = out / "base-checkout"
    if not base.exists():
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(base),
                        args.base], check=True)
    if not (base / ".venv" / "bin" / "telerehab").exists():
        subprocess.run([sys.executable, "-m", "venv", str(base / ".venv")], check=True)
        subprocess.run([str(base / ".venv" / "bin" / "pip"), "install", "-q", "-e", str(base)],
                       check=True)
    return base


def _first_difference(a: Any, b: Any, where: str = "") -> str:
    if isinstance(a, dict) and isinstance(b, dict):
        for key in sorted(set(a) | set(b)):
            if key not in a or key not in b:
                return f"{where}.{key}: only in {'new' if key in b else 'base'}"
            found = _first_difference(a[key], b[key], f"{where}.{key}")
            if found:
                return found
        return ""
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return f"{where}: {len(a)} vs {len(b)} items"
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            found = _first_difference(x, y, f"{where}[{i}]")
            if found:
                return found
        return ""
    return "" if a == b else f"{where}: base {a!r}, new {b!r}"


def _numbers(obj: Any, prefix: str) -> dict[str, float]:
    found: dict[str, float] = {}
    if isinstance(obj, dict):
        for key, value in obj.items():
            found.update(_numbers(value, f"{prefix}.{key}"))
    elif isinstance(obj, bool):
        pass
    elif isinstance(obj, int | float):
        found[prefix] = float(obj)
    return found


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", default="a1054b6", help="the commit to compare against")
    parser.add_argument("--base-dir", default=None,
                        help="an existing checkout of the base with its .venv (skips the setup)")
    parser.add_argument("--out", required=True, help="work folder (runs, logs)")
    parser.add_argument("--rounds", type=int, default=1, help="bench runs per side, interleaved")
    parser.add_argument("--tolerance", type=float, default=0.10,
                        help="largest allowed |new/base - 1| of the watched figures")
    parser.add_argument("--skip", choices=["experiments", "bench"], action="append", default=[])
    args = parser.parse_args(argv)
    out = Path(args.out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    base = _base_checkout(args, out)
    sides = {"base": base, "new": ROOT}
    exe = {name: str(path / ".venv" / "bin" / "telerehab") for name, path in sides.items()}
    failed = False
    if "experiments" not in args.skip:
        print("reports (byte for byte):")
        for name, cmd in EXPERIMENTS.items():
            digests = {}
            reports = {}
            for side, path in sides.items():
                run_dir = out / f"{side}-{name}"
                _run([exe[side], *cmd, "--out", str(run_dir)], path, out / f"{side}-{name}.log")
                raw = (run_dir / "report.json").read_bytes()
                digests[side] = hashlib.sha256(raw).hexdigest()
                reports[side] = json.loads(raw)
            same = digests["base"] == digests["new"]
            failed |= not same
            print(f"{name}: {'identical' if same else 'DIFFERENT'} "
                  f"(sha256 {digests['base'][:16]} base, {digests['new'][:16]} new)"
                  + ("" if same else f"; first difference {_first_difference(*reports.values())}"))
    if "bench" not in args.skip:
        print(f"benchmarks ({args.rounds} interleaved round(s) per side):")
        figures: dict[str, dict[str, list[float]]] = {"base": {}, "new": {}}
        for round_no in range(args.rounds):
            for bench, cmd in BENCHES.items():
                order = ("base", "new") if round_no % 2 == 0 else ("new", "base")
                for side in order:
                    text = _run([exe[side], *cmd], sides[side],
                                out / f"{side}-bench-{bench}-{round_no}.log")
                    last = json.loads(text.strip().splitlines()[-1])
                    for key, value in _numbers(last, bench).items():
                        figures[side].setdefault(key, []).append(value)
        print(f"{'figure':44s} {'base':>12s} {'new':>12s} {'new/base':>9s}")
        for key in sorted(set(figures["base"]) & set(figures["new"])):
            b = statistics.median(figures["base"][key])
            n = statistics.median(figures["new"][key])
            ratio = n / b if b else float("nan")
            watched = key in WATCH
            bad = watched and not abs(ratio - 1.0) <= args.tolerance
            failed |= bad
            print(f"{key:44s} {b:12.4g} {n:12.4g} {ratio:9.3f}"
                  + ("  <- watched" if watched else "") + ("  OUT OF TOLERANCE" if bad else ""))
        missing = set(WATCH) - set(figures["new"])
        if missing:
            print(f"watched figures missing: {sorted(missing)}")
            failed = True
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
