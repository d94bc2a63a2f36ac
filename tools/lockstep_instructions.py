"""Instructions per lockstep tick, counted by Valgrind: a figure the VM's speed does not move.

    .venv/bin/python tools/lockstep_instructions.py [--short-s 1.0] [--long-s 3.0]

``lockstep_inproc_rtf`` (``telerehab bench link``) is wall-clock speed, and on this shared
two-core VM the same commit has given 6.5× and 3.9× on one day (a bare ``mj_step`` 122× and 58×).
Valgrind's callgrind counts the instructions a run executes instead, which repeats to within a
percent whatever else the host does. Each workload runs twice under callgrind, ``--short-s`` and
``--long-s`` simulated seconds; the difference divided by the ticks between is the steady-state
cost of one tick (start-up, imports and the first warnings cancel):

- ``pair``: master and slave in one process over the in-memory link, lockstep — the run
  ``lockstep_inproc_rtf`` times;
- ``station``: the slave station alone (physics, Pinocchio, controller, safety; no link, no
  master) — the bench's ``baseline_station_alone_rtf``;
- ``mj_step``: a bare MuJoCo step of the same scene.

The same run also times ``pair`` natively, which gives this host's instruction rate right now
and so the instructions a tick may cost to reach the 10× target (100 µs per tick) at that rate.
The short runs start after the first safety warning (0.73 s), the long ones end before the next
(7.97 s), so both count the same one-off work.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

WORKLOADS = ("pair", "station", "mj_step")
TARGET_RTF = 10.0
_COLLECTED = re.compile(r"Collected\s*:\s*(\d+)")


def collected_instructions(valgrind_log: str) -> int:
    """The instruction count callgrind printed at exit (its ``Collected : N`` line).

    Raises:
        ValueError: the log has no such line (the run failed before its end).
    """
    found = _COLLECTED.findall(valgrind_log)
    if not found:
        tail = "\n".join(valgrind_log.strip().splitlines()[-5:])
        raise ValueError(f"no 'Collected : N' line in the callgrind output; it ended with:\n{tail}")
    return int(found[-1])


def per_tick(short: int, long: int, short_ticks: int, long_ticks: int) -> float:
    """Instructions per tick between two runs of the same workload.

    Raises:
        ValueError: the long run is not longer, or it counted fewer instructions.
    """
    if long_ticks <= short_ticks:
        raise ValueError(f"long run has {long_ticks} ticks, not more than {short_ticks}")
    if long < short:
        raise ValueError(f"long run counted {long} instructions, fewer than the short {short}")
    return (long - short) / (long_ticks - short_ticks)


def _child(workload: str, duration_s: float) -> dict[str, float]:
    """Run one workload for ``duration_s`` simulated seconds.

    Returns:
        The ticks run and, for ``pair``, the loop's real-time factor.
    """
    import logging

    logging.disable(logging.WARNING)
    from telerehab.config.slave import SlaveConfig

    if workload == "pair":
        from telerehab.config.master import MasterConfig
        from telerehab.session import run_pair
        from telerehab.teleoperator.build import build_operator

        master_cfg = MasterConfig()
        pair = run_pair(
            master_cfg, SlaveConfig(), build_operator(master_cfg), duration_s, "lockstep"
        )
        return {"ticks": pair.ticks, "rtf": pair.timing.realtime_factor}
    import mujoco

    from telerehab.robot.station import SlaveStation

    station = SlaveStation(SlaveConfig())
    station.hold(False)
    n = round(duration_s / station.dt_s)
    if workload == "station":
        for _ in range(n):
            station.tick(velocity_cmd_m_s=0.0)
    else:
        model, data = station.sim.model, station.sim.data
        for _ in range(n):
            mujoco.mj_step(model, data)
    return {"ticks": n}


def _counted(valgrind: str, workload: str, duration_s: float, folder: Path) -> tuple[int, int]:
    """(instructions, ticks) of one workload under callgrind."""
    out = folder / f"{workload}-{duration_s}.callgrind"
    done = subprocess.run(
        [valgrind, "--tool=callgrind", f"--callgrind-out-file={out}", sys.executable, __file__,
         "--child", workload, "--duration-s", str(duration_s)],
        capture_output=True, text=True, check=False,
    )
    if done.returncode != 0:
        raise RuntimeError(
            f"{workload} {duration_s} s under callgrind failed:\n{done.stderr[-2000:]}"
        )
    ticks = int(json.loads(done.stdout.strip().splitlines()[-1])["ticks"])
    return collected_instructions(done.stderr), ticks


def _native_us_per_tick(duration_s: float) -> float:
    """``pair`` natively, best of two runs: µs per tick of its loop (as the bench times it)."""
    best_rtf = 0.0
    for _ in range(2):
        done = subprocess.run(
            [sys.executable, __file__, "--child", "pair", "--duration-s", str(duration_s)],
            check=True, capture_output=True, text=True,
        )
        best_rtf = max(best_rtf, json.loads(done.stdout.strip().splitlines()[-1])["rtf"])
    return 1e3 / best_rtf


def main(argv: list[str] | None = None) -> int:
    """Count every workload at both lengths, two runs at a time; print the table and a JSON line."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--short-s", type=float, default=1.0, help="simulated length, short run")
    parser.add_argument("--long-s", type=float, default=3.0, help="simulated length, long run")
    parser.add_argument("--child", choices=WORKLOADS, help=argparse.SUPPRESS)
    parser.add_argument("--duration-s", type=float, default=1.0, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child is None and not 0.0 < args.short_s < args.long_s:
        parser.error(f"need 0 < --short-s < --long-s; got {args.short_s} and {args.long_s}")
    if args.child is not None:
        print(json.dumps(_child(args.child, args.duration_s)))
        return 0
    valgrind = shutil.which("valgrind")
    if valgrind is None:
        print("valgrind is not on PATH (Debian: apt-get install valgrind)", file=sys.stderr)
        return 2
    with (
        tempfile.TemporaryDirectory(prefix="telerehab-callgrind-") as tmp,
        ThreadPoolExecutor(2) as pool,  # this host's two cores
    ):
        jobs = {
            (w, d): pool.submit(_counted, valgrind, w, d, Path(tmp))
            for w in WORKLOADS
            for d in (args.short_s, args.long_s)
        }
        counts = {key: job.result() for key, job in jobs.items()}
    cost = {}
    for w in WORKLOADS:
        (short, short_ticks), (long, long_ticks) = counts[w, args.short_s], counts[w, args.long_s]
        cost[w] = per_tick(short, long, short_ticks, long_ticks)
    us_per_tick = _native_us_per_tick(args.long_s)
    rate = cost["pair"] / us_per_tick  # instructions per µs, this host, now
    budget = rate * 1e3 / TARGET_RTF  # a 1 ms tick (1 kHz, the default) in 1/TARGET_RTF of its time
    for w in WORKLOADS:
        print(f"{w:<8} {cost[w] / 1e3:8.1f} k instructions per tick")
    print(f"pair natively {us_per_tick:.1f} µs per tick ({1e3 / us_per_tick:.2f}× real time): "
          f"{rate:.0f} instructions per µs; {TARGET_RTF:g}× needs a tick within "
          f"{budget / 1e3:.0f} k at that rate")
    print(json.dumps({"instructions_per_tick": cost, "pair_us_per_tick": us_per_tick,
                      "instructions_per_us": rate, "target_budget_instructions": budget}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
