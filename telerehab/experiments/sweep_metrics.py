"""The delay sweep's figures of merit: tracking errors, oscillation, generated energy, verdict."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

from telerehab.data import Dataset, EpisodeInfo

F64 = NDArray[np.float64]

OPENED_M: Final = 0.24
"""A demonstration opened the drawer when it ended past this [m]."""
OSCILLATION_WINDOW_S: Final = 2.0
OSCILLATION_SMOOTH_S: Final = 0.5
OSCILLATION_FORCE_N: Final = 5.0
GENERATED_ENERGY_J: Final = 0.5
"""Unstable when the link generated more than this energy (the network's energy growth) [J].

Measured in the stiff contact without passivity control: 0.14 J at 0 ms (the one tick of any
sampled loop), 1.5 J at 5 ms, 6 J at 20 ms; with TDPA at most E_tol (1 mJ) at every delay."""

Columns = dict[str, F64]
"""A trial's signals: the slave's columns prefixed ``slave_``, the master's ``master_``."""


def oscillation(signal: F64, window: int, smooth: int) -> float:
    """Peak-to-peak of what is faster than ``smooth`` samples in the last ``window`` samples.

    The signal minus its centred moving average over ``smooth`` samples: a slow creep (the
    therapist's correction still integrating, the handle drifting to its stop) is not an
    oscillation; what changes within a fraction of a second is.
    """
    tail = np.asarray(signal[-window:], dtype=np.float64)
    if tail.size <= smooth or smooth < 2:
        return 0.0
    mean = np.convolve(tail, np.ones(smooth) / smooth, mode="valid")
    half = smooth // 2
    resid = tail[half : half + mean.size] - mean
    return float(resid.max() - resid.min())


def network_generated_j(
    master_in_j: F64, master_out_j: F64, slave_in_j: F64, slave_out_j: F64
) -> float:
    """The most energy the link created: max over ticks of (out − in) summed over both ports [J].

    A passive network never gives out more than it took in; a delayed direct force reflection
    does (the energy growth behind its instability). The two sides' rows are the same ticks
    in lockstep; the shorter run bounds the comparison.
    """
    n = min(master_in_j.size, slave_in_j.size)
    if n == 0:
        return 0.0
    out = master_out_j[:n] + slave_out_j[:n]
    return float(np.max(out - master_in_j[:n] - slave_in_j[:n]))


def contact_metrics(run: Columns, dt_s: float, force_limit_n: float) -> dict[str, Any]:
    """Figures of the stiff-contact trial and the stability verdict (rule in the README).

    Unstable when the interaction force reached the slave's force limit, when the force
    still oscillates over the last 2 s (peak-to-peak about its 0.5 s moving average above 5 N)
    while the therapist pushes steadily, or when the link generated energy: the energy out of
    the network at both ports minus the energy into it (each side's own port observer, same
    tick) rose above ``GENERATED_ENERGY_J``.
    """
    force = run["slave_force_n"]
    window = round(OSCILLATION_WINDOW_S / dt_s)
    smooth = round(OSCILLATION_SMOOTH_S / dt_s)
    f_osc = oscillation(force, window, smooth)
    h_osc = oscillation(run["master_handle_m"], window, smooth)
    peak = float(np.abs(force).max())
    # The handle's wiggle is reported, not judged: with the rendered force saturated at the
    # device's limit the operator's own motor noise moves it (measured: 7 mm at 0 ms delay).
    generated = network_generated_j(
        run["master_energy_in_j"],
        run["master_energy_out_j"],
        run["slave_energy_in_j"],
        run["slave_energy_out_j"],
    )
    unstable = (
        peak >= force_limit_n or f_osc > OSCILLATION_FORCE_N or generated > GENERATED_ENERGY_J
    )
    return {
        "peak_force_n": peak,
        "network_generated_j": generated,
        "force_oscillation_n": f_osc,
        "handle_oscillation_m": h_osc,
        "stable": not unstable,
        "dissipated_j": float(run["master_pc_dissipated_j"][-1] + run["slave_pc_dissipated_j"][-1]),
    }


def demo_metrics(
    dataset: Dataset, infos: Sequence[EpisodeInfo], force_scale: float
) -> dict[str, float]:
    """RMS master–slave position error, rendered–measured force error, peaks, over the demos."""
    pos_err, force_err, peak, opened, dissipated = [], [], 0.0, [], 0.0
    generated = 0.0
    for info in infos:
        ep = dataset.load(info.episode_id)
        engaged = ep.column("hold") == 0.0
        xs = ep.column("s_m")
        xm = ep.column("master_cmd_position_m")
        ok = engaged & np.isfinite(xm)
        # The master's command is in slave coordinates; the slave re-anchors at engagement.
        offset = float(np.median((xs - xm)[ok][:50])) if ok.any() else 0.0
        pos_err.append((xs - xm - offset)[ok])
        rendered = ep.column("master_rendered_force_n")
        measured = force_scale * ep.column("force_n")
        force_err.append((rendered - measured)[ok])
        peak = max(peak, float(np.abs(ep.column("force_n")).max()))
        opened.append(float(ep.column("drawer_m")[-1]) >= OPENED_M)
        dissipated += float(
            ep.column("pc_dissipated_j")[-1] + ep.column("master_pc_dissipated_j")[-1]
        )
        generated = max(
            generated,
            network_generated_j(
                ep.column("master_energy_in_j"),
                ep.column("master_energy_out_j"),
                ep.column("energy_in_j"),
                ep.column("energy_out_j"),
            ),
        )
    pe = np.concatenate(pos_err) if pos_err else np.zeros(1)
    fe = np.concatenate(force_err) if force_err else np.zeros(1)
    return {
        "rms_position_error_mm": 1e3 * float(np.sqrt(np.mean(pe * pe))),
        "rms_force_error_n": float(np.sqrt(np.mean(fe * fe))),
        "demo_peak_force_n": peak,
        "drawer_opened": bool(all(opened)),
        "demos_opened": int(sum(opened)),
        "demo_dissipated_j": dissipated,
        "demo_network_generated_j": generated,
    }
