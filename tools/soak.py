"""Soak: a long lockstep session and a long real-time session over Zenoh, two real processes.

Prints, per run and per side, the resident memory after warm-up and at the end (growth in %,
target <= 5 %) and the loop's timing in the first and the last window (no growth of lateness in
real time; no drop of the tick rate in lockstep). Not a test: it runs for 40 minutes by default.

    .venv/bin/python tools/soak.py                       # 30 min lockstep + 10 min real time
    .venv/bin/python tools/soak.py --lockstep-s 120 --realtime-s 60   # a quick look
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from telerehab.harness import Pair, loopback_endpoint, write_pair_configs

WARMUP_FRACTION = 0.1
WINDOW_FRACTION = 0.1


def rss_kib(pid: int) -> int | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        return None
    return None


def run(clock: str, duration_s: float, folder: Path, sample_s: float) -> dict[str, object]:
    endpoint = loopback_endpoint()
    configs = write_pair_configs(folder, f"soak-{clock}-{endpoint.rsplit(':', 1)[1]}",
                                 listen=[endpoint], connect=[endpoint])
    samples: dict[str, list[tuple[float, int]]] = {"slave": [], "master": []}
    with Pair(folder, configs) as pair:
        procs = {role: pair.start(role, ["--clock", clock, "--duration-s", str(duration_s)])
                 for role in ("slave", "master")}
        t0 = time.monotonic()
        while any(p.running() for p in procs.values()):
            for role, p in procs.items():
                kib = rss_kib(p.pid) if p.running() else None
                if kib is not None:
                    samples[role].append((time.monotonic() - t0, kib))
            time.sleep(sample_s)
    out: dict[str, object] = {"clock": clock, "duration_s": duration_s}
    for role, p in procs.items():
        if p.returncode != 0:
            raise SystemExit(f"{role} ({clock}) failed: {p.log_text().strip().splitlines()[-3:]}")
        mem = np.array([kib for _, kib in samples[role]], dtype=float)
        times = np.array([t for t, _ in samples[role]])
        warm = mem[times >= WARMUP_FRACTION * times[-1]] if mem.size else mem
        growth = 100.0 * (warm[-1] - warm[0]) / warm[0] if warm.size >= 2 else float("nan")
        wall = p.signals()["wall_time_s"]
        n = wall.size
        w = max(10, int(WINDOW_FRACTION * n))
        period = 1e-3
        if clock == "realtime":
            late = (wall - wall[0]) - np.arange(n) * period  # behind the ideal schedule [s]
            # Each window relative to its own median: a constant offset of the schedule (the
            # first tick's own lateness, a re-anchoring after an overrun) is not lateness.
            first = late[w:2 * w] - np.median(late[w:2 * w])
            last = late[-w:] - np.median(late[-w:])
            timing = {"lateness_p99_first_ms": 1e3 * float(np.percentile(first, 99)),
                      "lateness_p99_last_ms": 1e3 * float(np.percentile(last, 99))}
        else:
            rate_first = w / float(wall[2 * w] - wall[w])
            rate_last = w / float(wall[-1] - wall[-w])
            timing = {"ticks_per_s_first": rate_first, "ticks_per_s_last": rate_last}
        out[role] = {"rss_after_warmup_mib": float(warm[0]) / 1024 if warm.size else None,
                     "rss_end_mib": float(warm[-1]) / 1024 if warm.size else None,
                     "rss_growth_pct": growth, **timing}
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lockstep-s", type=float, default=1800.0,
                        help="simulated seconds of the lockstep run")
    parser.add_argument("--realtime-s", type=float, default=600.0)
    parser.add_argument("--sample-s", type=float, default=2.0, help="memory sampling period")
    args = parser.parse_args()
    results = []
    with tempfile.TemporaryDirectory(prefix="telerehab-soak-") as tmp:
        for clock, duration in (("lockstep", args.lockstep_s), ("realtime", args.realtime_s)):
            folder = Path(tmp) / clock
            folder.mkdir()
            result = run(clock, duration, folder, args.sample_s)
            results.append(result)
            for role in ("slave", "master"):
                r = result[role]
                assert isinstance(r, dict)
                verdict = "ok" if r["rss_growth_pct"] <= 5.0 else "GROWS"
                figures = ", ".join(f"{k} {v:.3f}" for k, v in r.items()
                                    if isinstance(v, float) and k != "rss_growth_pct")
                print(f"{clock:8s} {role:6s} memory growth after warm-up "
                      f"{r['rss_growth_pct']:+.2f} % ({verdict}); {figures}", flush=True)
    print(json.dumps(results, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
