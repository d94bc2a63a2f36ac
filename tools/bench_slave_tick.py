"""Time one slave control tick (SlaveStation.tick) and its parts; optionally against a baseline.

    .venv/bin/python tools/bench_slave_tick.py                       # this checkout only
    .venv/bin/python tools/bench_slave_tick.py --baseline /tmp/orig  # vs. a copy of the package

``--baseline DIR`` (repeatable) names a folder holding another ``telerehab`` package (e.g. a copy
of the original sources), labelled by the folder's name. Each round runs one worker process per
variant, in turn, so all are measured in the same run on the same (shared) machine; the figures
printed are the best over rounds. Each worker also records a short TMKT trajectory and the
parent prints how far each variant's trajectory is from the first baseline's.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import subprocess
import sys
import tempfile
import time
import timeit
from pathlib import Path
from typing import Any

import numpy as np

WARMUP_TICKS = 200
TICKS = 5000
REPEATS = 5
PART_NUMBER = 2000
TRAJECTORY_TICKS = 3000
PARTS = (
    "compute", "kinematics", "grip_state", "mj_step", "guard", "wrench", "limit_reference",
    "saturate", "state_kw",
)


def _fresh_station() -> Any:
    from telerehab.config.slave import SlaveConfig
    from telerehab.robot.station import SlaveStation

    station = SlaveStation(SlaveConfig())
    station.hold(False)
    return station


def time_ticks(repeats: int) -> float:
    """Best over ``repeats`` rounds of the median tick time [µs] (each round from a reset)."""
    station = _fresh_station()
    clock = time.perf_counter_ns
    medians = []
    times = np.zeros(TICKS)
    for _ in range(repeats):
        station.reset()
        station.hold(False)
        for _ in range(WARMUP_TICKS):
            station.tick(velocity_cmd_m_s=0.05)
        tick = station.tick
        for k in range(TICKS):
            t0 = clock()
            tick(velocity_cmd_m_s=0.05)
            times[k] = clock() - t0
        medians.append(float(np.median(times)) * 1e-3)
    return min(medians)


def time_parts() -> dict[str, float]:
    """Each part of a tick alone, at a mid-run state [µs per call], timeit best of 5.

    A part the measured package lacks is left out (printed as "—").
    """
    import mujoco

    station = _fresh_station()
    for _ in range(WARMUP_TICKS):
        station.tick(velocity_cmd_m_s=0.05)
    sim, ctrl, safety = station.sim, station.controller, station.safety
    q, qd = sim.q_rad.copy(), sim.qd_rad_s.copy()
    force, torque = (np.array(x) for x in sim.wrist_wrench_world())
    guard = np.zeros(7)
    tau = np.array(station._tau)
    s, s_ref, sd_ref, f = station._s_m, station.s_ref_m, station.sd_ref_m_s, 1.0
    t = sim.time_s
    snapshot = mujoco.MjData(sim.model)
    mujoco.mj_copyData(snapshot, sim.model, sim.data)
    state_cls = type(station.tick(velocity_cmd_m_s=0.05))
    mujoco.mj_copyData(sim.data, sim.model, snapshot)

    def state() -> object:
        return state_cls(
            time_s=t, s_m=s, sd_m_s=sd_ref, s_ref_m=s_ref, sd_ref_m_s=sd_ref, force_n=f,
            drawer_m=0.1, error_m=0.0, off_axis_m=0.0, rotation_error_rad=0.0,
            limits_active=False,
        )

    calls = {
        "compute": lambda: ctrl.compute(q, qd, s_ref, sd_ref, 0.0, f, guard, force, torque),
        "kinematics": lambda: station.dynamics.kinematics(q, qd),
        "mj_step": lambda: mujoco.mj_step(sim.model, sim.data),
        "guard": lambda: safety.joint_guard_accel(q, qd, guard, t),
        "wrench": sim.wrist_wrench_world,
        "limit_reference": lambda: safety.limit_reference(s, s_ref, sd_ref, 0.0, f, t, True),
        "saturate": lambda: safety.saturate_torque(tau, t),
        "state_kw": state,
    }
    if hasattr(station.dynamics, "grip_state"):  # the controller's form of kinematics (newer)
        calls["grip_state"] = lambda: station.dynamics.grip_state(q, qd)
    out = {}
    for name, call in calls.items():
        restore = "mujoco.mj_copyData(sim.data, sim.model, snapshot)"
        runs = timeit.repeat(
            call, setup=restore, number=PART_NUMBER, repeat=5,
            globals={"mujoco": mujoco, "sim": sim, "snapshot": snapshot},
        )
        out[name] = min(runs) / PART_NUMBER * 1e6
    return out


def record_trajectory(path: str) -> None:
    """TMKT, 0.05·sin(πt) m/s with the drawer attached: q, τ, s, F per tick, saved to ``path``."""
    station = _fresh_station()
    n = TRAJECTORY_TICKS
    q, tau, s, f = np.zeros((n, 7)), np.zeros((n, 7)), np.zeros(n), np.zeros(n)
    for k in range(n):
        state = station.tick(velocity_cmd_m_s=0.05 * np.sin(2 * np.pi * 0.5 * k * station.dt_s))
        q[k], tau[k] = station.sim.q_rad, station._tau
        s[k], f[k] = state.s_m, state.force_n
    np.savez(path, q=q, tau=tau, s_m=s, force_n=f)


def worker(repeats: int, trajectory: str | None) -> int:
    """Measure this interpreter's ``telerehab``; print one JSON object."""
    import telerehab

    logging.disable(logging.WARNING)
    result: dict[str, Any] = {"package": str(Path(telerehab.__file__).parent)}
    result["tick_us"] = time_ticks(repeats)
    result["parts_us"] = time_parts()
    if trajectory:
        record_trajectory(trajectory)
    print(json.dumps(result))
    return 0


def _run_worker(pythonpath: str | None, repeats: int, trajectory: str) -> dict[str, Any]:
    env = dict(os.environ)
    if pythonpath is not None:
        env["PYTHONPATH"] = pythonpath + os.pathsep + env.get("PYTHONPATH", "")
    cmd = [sys.executable, __file__, "--worker", "--repeats", str(repeats),
           "--trajectory", trajectory]
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
    result: dict[str, Any] = json.loads(done.stdout.strip().splitlines()[-1])
    return result


def _max_rel_diff(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / max(float(np.max(np.abs(b))), 1e-300))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", action="append", default=[],
                        help="folder holding a baseline `telerehab` package (repeatable)")
    parser.add_argument("--rounds", type=int, default=3, help="worker runs per variant")
    parser.add_argument("--repeats", type=int, default=REPEATS, help="5000-tick runs per worker")
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--trajectory", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        return worker(args.repeats, args.trajectory)
    from telerehab.robot.scenes import scenes_dir

    os.environ.setdefault("TELEREHAB_SCENES", str(scenes_dir()))
    variants: dict[str, str | None] = {Path(b).name: str(Path(b).resolve()) for b in args.baseline}
    if len(variants) != len(args.baseline) or "current" in variants:
        parser.error("baseline folders need distinct names other than 'current'")
    variants["current"] = None
    best: dict[str, dict[str, Any]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.rounds):
            for name, path in variants.items():
                r = _run_worker(path, args.repeats, str(Path(tmp) / f"{name}.npz"))
                b = best.setdefault(name, {"package": r["package"], "tick_us": np.inf,
                                           "parts_us": dict.fromkeys(PARTS, np.inf)})
                b["tick_us"] = min(b["tick_us"], r["tick_us"])
                for part, us in r["parts_us"].items():
                    b["parts_us"][part] = min(b["parts_us"][part], us)
        trajectories = {name: dict(np.load(Path(tmp) / f"{name}.npz")) for name in variants}
    names = list(variants)
    print(f"slave tick, TMKT 0.05 m/s, best of {args.rounds} rounds × {args.repeats} × "
          f"{TICKS} ticks (median per run) [µs]")
    for name in names:
        print(f"  {name:9s} {best[name]['package']}")
    ratio = f"  {names[0]}/current" if len(names) > 1 else ""
    print(f"{'':16s}" + "".join(f"{n[:9]:>10s}" for n in names) + ratio)
    rows = [("tick", "tick_us")] + [(p, p) for p in PARTS]
    for label, key in rows:
        vals = [best[n]["tick_us"] if key == "tick_us" else best[n]["parts_us"][key]
                for n in names]
        ratio = f"{vals[0] / vals[-1]:9.2f}×" if len(vals) > 1 and np.isfinite(vals[0]) else ""
        print(f"  {label:14s}" + "".join(
            f"{v:10.2f}" if np.isfinite(v) else f"{'—':>10s}" for v in vals) + ratio)
    ref = trajectories[names[0]]
    for name in names[1:]:
        diffs = {k: _max_rel_diff(trajectories[name][k], ref[k]) for k in ref}
        print(f"{TRAJECTORY_TICKS}-tick TMKT sine, max |{name} − {names[0]}| / max|{names[0]}|: "
              + ", ".join(f"{k} {v:.1e}" for k, v in diffs.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
