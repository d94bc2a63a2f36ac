"""The TMKT velocity ripple (issue 17), one change at a time: what causes it, what removes it.

    .venv/bin/python tools/ripple_ablation.py [--seeds 0-4] [--variants a,b] [--participant 1]
                                              [--json OUT.json] [--contact-delays-ms 0,50]

For every variant and seed it runs one TMKT demonstration (master and slave in lockstep in one
process, 0 ms delay, :func:`telerehab.experiments.demonstrations.run_tmkt_trial`) and one RMKT
demonstration (the same simulated therapist's hand on the slave, ``run_rmkt_trial``): the
participant ``--participant``, trial 0, of the default configs with that seed. It prints the
ripple of the slave's velocity (:func:`telerehab.experiments.ripple.velocity_ripple_m_s`:
RMS about its centred 50 ms moving average, over the moving part), mean ± std over the seeds
with the range, the ripple of the velocity command the slave received, the drawer's largest
opening (smallest over the seeds) and the largest |F| at the wrist. Deterministic: the same
seeds give the same table.

With ``--contact-delays-ms`` it runs, per variant, the delay sweep's stiff-contact trial instead
(the drawer blocked at 200 mm, the therapist pushing on; passivity off; the sweep's seed 0 and
participant) at each delay, and prints its peak wrist force and the sweep's verdict.

Each variant changes one thing of ``old`` (main before issue 17: the master's velocity as it
arrived, F_e fed to the TMKT impedance) or of ``new`` (the default now: the master's velocity
low-passed at ``controller.tmkt_master_filter_hz`` = 3 Hz, F_e still fed); ``no F_e (paper)``
is seed 003's ẋ_d instead of F_e (``controller.tmkt_force_input = "none"``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from telerehab.config.master import MasterConfig
from telerehab.config.slave import SlaveConfig
from telerehab.experiments.demonstrations import (
    RMKT_COLUMNS,
    TMKT_COLUMNS,
    run_rmkt_trial,
    run_tmkt_trial,
)
from telerehab.experiments.ripple import velocity_ripple_m_s
from telerehab.teleoperator.build import build_therapist

Configs = tuple[MasterConfig, SlaveConfig]
Variant = Callable[[MasterConfig, SlaveConfig], Configs]


def _controller(**changes: Any) -> Variant:
    """A variant changing fields of the slave's ``controller``."""

    def apply(m: MasterConfig, s: SlaveConfig) -> Configs:
        return m, dataclasses.replace(s, controller=dataclasses.replace(s.controller, **changes))

    return apply


def _then(first: Variant, second: Variant) -> Variant:
    def apply(m: MasterConfig, s: SlaveConfig) -> Configs:
        return second(*first(m, s))

    return apply


def _no_friction(m: MasterConfig, s: SlaveConfig) -> Configs:
    return m, dataclasses.replace(s, drawer=dataclasses.replace(s.drawer, coulomb_friction_n=0.0))


def _no_motor_noise(m: MasterConfig, s: SlaveConfig) -> Configs:
    therapist = dataclasses.replace(
        m.therapist, noise_force_fraction=(0.0, 0.0), noise_floor_n=(0.0, 0.0)
    )
    return dataclasses.replace(m, therapist=therapist), s


_OLD = _controller(tmkt_master_filter_hz=0.0, tmkt_force_input="full")
VARIANTS: dict[str, tuple[str, Variant]] = {
    "old": ("main before issue 17: master's velocity unfiltered, F_e fed, 50 Hz filter", _OLD),
    "old: drift 0": ("old without the drift term", _then(_OLD, _controller(
        tmkt_drift_gain_1_s=0.0))),
    "old: cmd filter 500 Hz": ("old with the station's command filter at 500 Hz (≈ none)",
                               _then(_OLD, _controller(tmkt_command_filter_hz=500.0))),
    "old: cmd filter 10 Hz": ("old with the station's command filter at 10 Hz",
                              _then(_OLD, _controller(tmkt_command_filter_hz=10.0))),
    "old: no friction": ("old with the drawer's Coulomb friction off", _then(_OLD, _no_friction)),
    "old: no motor noise": ("old without the therapist's motor noise",
                            _then(_OLD, _no_motor_noise)),
    "old: no F_e (paper)": ("old with ẋ_d instead of F_e (seed 003)", _then(_OLD, _controller(
        tmkt_force_input="none"))),
    "new": ("the default now: master's velocity low-passed at 3 Hz, F_e fed", _controller()),
    "new: no F_e (paper)": ("new with ẋ_d instead of F_e (tmkt_force_input = none)",
                            _controller(tmkt_force_input="none")),
    "new: master filter 5 Hz": ("new with the master filter at 5 Hz", _controller(
        tmkt_master_filter_hz=5.0)),
}


def _seeds(text: str) -> list[int]:
    """``0-4`` or ``0,3,7``."""
    if "-" in text:
        lo, hi = text.split("-")
        return list(range(int(lo), int(hi) + 1))
    return [int(s) for s in text.split(",")]


def _trial(variant: Variant, seed: int, participant: int, duration_s: float) -> dict[str, float]:
    """One TMKT and one RMKT demonstration of a variant and seed: their figures."""
    master, slave = variant(MasterConfig(seed=seed), SlaveConfig(seed=seed))
    dt = slave.sim.timestep_s
    rows: list[tuple[float, ...]] = []
    therapist = build_therapist(master, participant=participant, trial=0)
    run_tmkt_trial(master, slave, therapist, duration_s, rows.append)
    tmkt = dict(zip(TMKT_COLUMNS, np.array(rows).T, strict=True))
    rows = []
    therapist = build_therapist(master, participant=participant, trial=0)
    run_rmkt_trial(slave, therapist, duration_s, rows.append, reference=therapist.reference)
    rmkt = dict(zip(RMKT_COLUMNS, np.array(rows).T, strict=True))
    return {
        "tmkt_ripple_mm_s": 1e3 * velocity_ripple_m_s(tmkt["sd_m_s"], dt),
        "tmkt_command_ripple_mm_s": 1e3 * velocity_ripple_m_s(tmkt["cmd_velocity_m_s"], dt),
        "tmkt_drawer_max_mm": 1e3 * float(tmkt["drawer_m"].max()),
        "tmkt_peak_force_n": float(np.abs(tmkt["force_n"]).max()),
        "rmkt_ripple_mm_s": 1e3 * velocity_ripple_m_s(rmkt["sd_m_s"], dt),
        "rmkt_drawer_max_mm": 1e3 * float(rmkt["drawer_m"].max()),
    }


def _contact(variant: Variant, delays_ms: list[float]) -> None:
    """The stiff-contact trial of the delay sweep per delay: peak force, the sweep's verdict."""
    from telerehab.experiments.sweep_config import SweepConfig, link_configs
    from telerehab.experiments.sweep_metrics import contact_metrics
    from telerehab.experiments.sweep_point import _contact_trial

    for delay in delays_ms:
        cfg = SweepConfig(delays_ms=(delay,), trials=1, seed=0)
        master, slave = variant(MasterConfig(seed=0), SlaveConfig(seed=0))
        master, slave = link_configs(master, slave, delay, cfg, "off")
        run = _contact_trial(master, slave, cfg)
        got = contact_metrics(run, slave.sim.timestep_s, slave.safety.max_force_n)
        print(f"    {delay:5.0f} ms: peak |F| {got['peak_force_n']:6.1f} N "
              f"(limit {slave.safety.max_force_n:.0f} N), stable {got['stable']}", flush=True)


def _spread(values: list[float]) -> str:
    a = np.array(values)
    return f"{a.mean():5.2f} ± {a.std():4.2f} ({a.min():.2f}–{a.max():.2f})"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="0-4", help="0-4 or 0,3,7")
    parser.add_argument("--variants", default=",".join(VARIANTS), help="comma-separated")
    parser.add_argument("--participant", type=int, default=1)
    parser.add_argument("--duration-s", type=float, default=10.0)
    parser.add_argument("--json", help="also write every figure here")
    parser.add_argument("--contact-delays-ms", help="run the stiff contact at these delays instead")
    args = parser.parse_args(argv)
    seeds = _seeds(args.seeds)
    names = [v.strip() for v in args.variants.split(",")]
    unknown = [n for n in names if n not in VARIANTS]
    if unknown:
        parser.error(f"unknown variants {unknown}; known: {', '.join(VARIANTS)}")
    if args.contact_delays_ms:
        delays = [float(d) for d in args.contact_delays_ms.split(",")]
        for name in names:
            print(name)
            _contact(VARIANTS[name][1], delays)
        return 0
    print(f"seeds {args.seeds}, participant {args.participant}, trial 0, 0 ms delay; "
          "ripple = RMS about the 50 ms centred moving average over the moving part [mm/s], "
          "mean ± std (min–max) over the seeds")
    header = (f"{'variant':22s} | {'TMKT ripple':24s} | {'TMKT command ripple':24s} | "
              f"{'RMKT ripple':24s} | drawer min [mm] | peak |F| [N]")
    print(header)
    print("-" * len(header))
    out: dict[str, Any] = {"seeds": seeds, "participant": args.participant, "variants": {}}
    for name in names:
        doc, variant = VARIANTS[name]
        start = time.perf_counter()
        per_seed = [_trial(variant, s, args.participant, args.duration_s) for s in seeds]
        cols = {k: [r[k] for r in per_seed] for k in per_seed[0]}
        opened = min(min(cols["tmkt_drawer_max_mm"]), min(cols["rmkt_drawer_max_mm"]))
        print(f"{name:22s} | {_spread(cols['tmkt_ripple_mm_s']):24s} | "
              f"{_spread(cols['tmkt_command_ripple_mm_s']):24s} | "
              f"{_spread(cols['rmkt_ripple_mm_s']):24s} | {opened:15.1f} | "
              f"{max(cols['tmkt_peak_force_n']):.1f}   ({time.perf_counter() - start:.0f} s)",
              flush=True)
        out["variants"][name] = {"doc": doc, "per_seed": per_seed}
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(out, f, indent=1, allow_nan=False, default=lambda x: None)
    return 0


if __name__ == "__main__":
    sys.exit(main())
