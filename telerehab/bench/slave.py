"""``telerehab bench slave``: the slave's figures, with a bare MuJoCo step as same-run baseline."""

from __future__ import annotations

import time
from typing import Any

import mujoco
import numpy as np

from telerehab.bench import slave_checks as checks
from telerehab.robot.rehab_sim import load_model

TICK_MEDIAN_TARGET_US = 100.0
TICK_P99_TARGET_US = 250.0


def bare_step_timing(n: int = 5000) -> dict[str, float]:
    """Median and p99 [µs] of ``mj_step`` alone on the same scene: what any controller adds to."""
    m = load_model("rehab_drawer")
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    d.ctrl[:7] = d.qfrc_bias[:7]
    times = np.zeros(n)
    clock = time.perf_counter_ns
    for k in range(n):
        t0 = clock()
        mujoco.mj_step(m, d)
        times[k] = clock() - t0
    return {
        "baseline_mj_step_us_median": float(np.median(times) * 1e-3),
        "baseline_mj_step_us_p99": float(np.percentile(times, 99) * 1e-3),
    }


def run_slave_bench(duration_s: float = 10.0) -> dict[str, Any]:
    """All of issue 2's figures: TDE vs model error, tracking, safety, and tick timing.

    Returns:
        A flat dict; ``targets_met`` tells whether the timing targets held on this machine.
    """
    out: dict[str, Any] = {}
    out.update(checks.tde_vs_model())
    out.update(checks.tmkt_tracking())
    out.update({f"rmkt_{k}": v for k, v in checks.rmkt_step_response().items()})
    out.update(checks.safety_checks())
    out.update(bare_step_timing())
    out.update(checks.tick_timing(duration_s))
    out["tick_over_bare_step"] = out["tick_us_median"] / out["baseline_mj_step_us_median"]
    out["targets"] = {"tick_us_median": TICK_MEDIAN_TARGET_US, "tick_us_p99": TICK_P99_TARGET_US}
    out["targets_met"] = bool(
        out["tick_us_median"] <= TICK_MEDIAN_TARGET_US and out["tick_us_p99"] <= TICK_P99_TARGET_US
    )
    return out
