"""The delay sweep's figures of merit: tracking errors, the observers' energies, the verdict."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

from telerehab.data import Dataset, EpisodeInfo
from telerehab.experiments.stability import TrialSignals, judge

F64 = NDArray[np.float64]

OPENED_M: Final = 0.24
"""A demonstration opened the drawer when it ended past this [m]."""
Columns = dict[str, F64]
"""A trial's signals: the slave's columns prefixed ``slave_``, the master's ``master_``."""


def network_generated_j(
    master_in_j: F64, master_out_j: F64, slave_in_j: F64, slave_out_j: F64
) -> float:
    """The port observers' view: max over ticks of (out − in) summed over both ports [J].

    Reported beside the raw-signal audit, not judged: with TDPA on, the controllers hold it
    under E_tol by construction. The shorter run bounds the comparison.
    """
    n = min(master_in_j.size, slave_in_j.size)
    if n == 0:
        return 0.0
    out = master_out_j[:n] + slave_out_j[:n]
    return float(np.max(out - master_in_j[:n] - slave_in_j[:n]))


def contact_metrics(run: Columns, dt_s: float) -> dict[str, Any]:
    """Figures of the stiff-contact trial that are reported, not judged.

    The observers' own energy balance (``observer_generated_j``) and the PCs' dissipation are
    the controllers' bookkeeping; the verdict (:func:`point_verdict`) reads raw signals only.
    The handle's wiggle: peak-to-peak of the handle about its 0.5 s moving average, whole trial.
    """
    generated = network_generated_j(
        run["master_energy_in_j"],
        run["master_energy_out_j"],
        run["slave_energy_in_j"],
        run["slave_energy_out_j"],
    )
    return {
        "observer_generated_j": generated,
        "handle_oscillation_m": _wiggle(run["master_handle_m"], round(0.5 / dt_s)),
        "dissipated_j": float(run["master_pc_dissipated_j"][-1] + run["slave_pc_dissipated_j"][-1]),
    }


def _wiggle(signal: F64, smooth: int) -> float:
    """Peak-to-peak of ``signal`` minus its centred moving average over ``smooth`` samples."""
    x = np.asarray(signal, dtype=np.float64)
    if x.size <= smooth or smooth < 2:
        return 0.0
    mean = np.convolve(x, np.ones(smooth) / smooth, mode="valid")
    half = smooth // 2
    resid = x[half : half + mean.size] - mean
    return float(resid.max() - resid.min())


def point_verdict(
    dataset: Dataset,
    infos: Sequence[EpisodeInfo],
    contact: Columns,
    dt_s: float,
    power_gain: float,
    force_limit_n: float,
) -> dict[str, Any]:
    """The point's stability from the raw signals of every demonstration and the contact trial.

    Returns:
        The whole point's verdict (``stable``, ``channel_energy_generated_j``,
        ``guard_active_ticks``, ``oscillation_n``, …) and the same figures for the
        demonstrations alone (``demo_`` prefix) and the contact trial alone (``contact_``).
    """
    demos = [
        TrialSignals.from_columns(
            {c: ep.column(c) for c in _RAW}, dt_s, "", "master_", power_gain
        )
        for ep in (dataset.load(info.episode_id) for info in infos)
    ]
    trial = TrialSignals.from_columns(contact, dt_s, "slave_", "master_", power_gain)
    row: dict[str, Any] = judge([*demos, trial], force_limit_n).as_row()
    row.update(judge(demos, force_limit_n).as_row("demo_"))
    row.update(judge([trial], force_limit_n).as_row("contact_"))
    return row


_RAW: Final = (
    "force_n",
    "sd_m_s",
    "force_limit_active",
    "speed_limit_active",
    "master_rendered_force_n",
    "master_handle_m_s",
)
"""The columns of a TMKT episode the verdict reads."""


def demo_metrics(
    dataset: Dataset, infos: Sequence[EpisodeInfo], force_scale: float
) -> dict[str, float]:
    """RMS master–slave position error, rendered–measured force error, drawers opened."""
    pos_err, force_err, opened, dissipated = [], [], [], 0.0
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
        "drawer_opened": bool(all(opened)),
        "demos_opened": int(sum(opened)),
        "demo_dissipated_j": dissipated,
        "demo_observer_generated_j": generated,
    }
