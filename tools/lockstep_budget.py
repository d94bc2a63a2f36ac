"""Where a lockstep tick of both sides in one process goes, and what compiling parts could gain.

    .venv/bin/python tools/lockstep_budget.py [--rounds 3] [--duration-s 5]

The figure of interest is ``lockstep_inproc_rtf`` of ``telerehab bench link`` (simulated seconds
per wall second of :func:`telerehab.session.run_pair` in lockstep, target 10, i.e.
100 µs per tick for master, slave and link together). This tool runs that same trial as it is
and with parts of its numeric Python replaced by stand-ins that cost (almost) nothing:

- ``prepare``: the controller's state-only half without its algebra (Pinocchio's kinematics
  still run, as they would beside any compiled controller; the task-space terms keep the
  values of the first tick);
- ``finish``: the controller's reference-dependent half and the torque (the first tick's
  torque is applied throughout);
- ``safety``: the reference limits, the torque saturation and the joint guard;
- ``therapist``: the simulated therapist's hand force.

A run with stand-ins is not a valid simulation (the robot does not do what it should); its
speed bounds what a compiled implementation of those parts could give, since compiled code
still costs more than nothing. Every variant runs in its own worker process, in turn, for
``--rounds`` rounds; the best of each is printed. The tool also checks whether MuJoCo releases
the GIL (two threads stepping two models), which decides whether anything of the two sides
could overlap in one CPython process.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from typing import Any

VARIANTS: dict[str, tuple[str, ...]] = {
    "as built": (),
    "prepare": ("prepare",),
    "finish": ("finish",),
    "safety": ("safety",),
    "therapist": ("therapist",),
    "all four": ("prepare", "finish", "safety", "therapist"),
}


def _replace(owner: type, name: str, stand_in: Callable[..., Any]) -> None:
    """Put ``stand_in`` in place of ``owner.name`` (this worker process only)."""
    setattr(owner, name, stand_in)


def _stub(parts: tuple[str, ...]) -> None:
    """Replace the named parts by near-free stand-ins (in this worker process only)."""
    from telerehab.robot import safety, tde_impedance
    from telerehab.teleoperator.operators import therapist

    controller = tde_impedance.TDEImpedanceController
    # The controller's halves run for real once per controller, so that the state the
    # stand-ins then leave alone (the factorised J Jᵀ, the torque) is a valid one: a physics
    # fed NaN or a falling robot would cost other than it does.
    if "prepare" in parts:
        real_prepare, prepared = controller.prepare, set()

        def prepare(self: Any, q: Any, qd: Any, guard_accel: Any = None) -> None:
            if id(self) not in prepared:
                prepared.add(id(self))
                real_prepare(self, q, qd, guard_accel)
                return
            self.dyn.grip_state(q, qd)

        _replace(controller, "prepare", prepare)
    if "finish" in parts:
        real_finish, finished = controller.finish, set()

        def finish(self: Any, *args: Any, **kwargs: Any) -> Any:
            if id(self) not in finished:
                finished.add(id(self))
                return real_finish(self, *args, **kwargs)
            return self.out

        _replace(controller, "finish", finish)
        _replace(controller, "commit", lambda self, tau: None)
    if "safety" in parts:
        layer = safety.SafetyLayer
        _replace(
            layer,
            "limit_reference",
            lambda self, s, s_ref, sd_ref, sdd_ref, f, t, integrate: (s_ref, sd_ref, sdd_ref),
        )
        _replace(layer, "saturate_torque", lambda self, tau, t: False)
        _replace(layer, "joint_guard_accel", lambda self, q, qd, out, t: False)
    if "therapist" in parts:
        _replace(therapist.SimulatedTherapist, "hand_force_n", lambda self, view: 1.0)


def _worker(parts: tuple[str, ...], duration_s: float) -> dict[str, float]:
    """One variant's lockstep trial in one process: its real-time factor."""
    import logging

    logging.disable(logging.WARNING)
    _stub(parts)
    from telerehab.config.master import MasterConfig
    from telerehab.config.slave import SlaveConfig
    from telerehab.session import run_pair
    from telerehab.teleoperator.build import build_operator

    master_cfg = MasterConfig()
    best = 0.0
    for _ in range(2):  # the first run warms the caches and the allocator
        pair = run_pair(
            master_cfg, SlaveConfig(), build_operator(master_cfg), duration_s, "lockstep"
        )
        best = max(best, pair.timing.realtime_factor)
    return {"rtf": best}


def _mujoco_releases_gil(steps: int = 20000) -> float:
    """Speed-up of two threads stepping two models over one thread stepping both in turn."""
    import mujoco

    from telerehab.config.slave import SlaveConfig
    from telerehab.robot.station import SlaveStation

    sims = [SlaveStation(SlaveConfig()).sim for _ in range(2)]

    def run(index: int) -> None:
        model, data = sims[index].model, sims[index].data
        for _ in range(steps):
            mujoco.mj_step(model, data)

    start = time.perf_counter()
    run(0)
    run(1)
    serial_s = time.perf_counter() - start
    threads = [threading.Thread(target=run, args=(i,)) for i in range(2)]
    start = time.perf_counter()
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    return serial_s / (time.perf_counter() - start)


def main(argv: list[str] | None = None) -> int:
    """Run every variant in turn for the rounds asked; print the table and a JSON line."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=3, help="rounds over all variants")
    parser.add_argument("--duration-s", type=float, default=5.0, help="simulated trial length")
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker is not None:
        parts = tuple(p for p in args.worker.split(",") if p)
        print(json.dumps(_worker(parts, args.duration_s)))
        return 0
    best: dict[str, float] = dict.fromkeys(VARIANTS, 0.0)
    for _ in range(args.rounds):
        for name, parts in VARIANTS.items():
            done = subprocess.run(
                [sys.executable, __file__, "--worker", ",".join(parts),
                 "--duration-s", str(args.duration_s)],
                check=True, capture_output=True, text=True,
            )
            rtf = json.loads(done.stdout.strip().splitlines()[-1])["rtf"]
            best[name] = max(best[name], rtf)
    base_us = 1e3 / best["as built"]
    print(f"{'variant':<12} {'rtf':>6} {'µs/tick':>8} {'saved µs':>9}")
    for name, rtf in best.items():
        us = 1e3 / rtf
        print(f"{name:<12} {rtf:6.2f} {us:8.1f} {base_us - us:9.1f}")
    gil = _mujoco_releases_gil()
    print(f"MuJoCo mj_step, 2 threads against 1: {gil:.2f}× (≈2 when it releases the GIL)")
    print(json.dumps({"rtf": best, "mujoco_two_thread_speedup": gil}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
