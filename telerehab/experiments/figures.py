"""Report figures of the learning experiments (matplotlib, Agg backend, PNG files)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402  (the backend must be chosen first)
import numpy as np  # noqa: E402
from numpy.typing import NDArray  # noqa: E402

F64 = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class PhasePlot:
    """One participant's velocity–position panel (seed 003 Fig. 7a/b).

    Attributes:
        title: the panel's title.
        demos: (position_m, velocity_m_s) per demonstration.
        imitation: (position_m, velocity_m_s) of the imitation run.
        reference: (position_m, velocity_m_s) of the reference trajectory.
        gmr: (position_m, mean_m_s, variance_m2_s2) of the GMR over the demonstrated range.
    """

    title: str
    demos: Sequence[tuple[F64, F64]]
    imitation: tuple[F64, F64]
    reference: tuple[F64, F64]
    gmr: tuple[F64, F64, F64]


def phase_figure(path: Path, panels: Sequence[PhasePlot], suptitle: str) -> Path:
    """Velocity against position, one panel per participant, in mm and mm/s."""
    n = len(panels)
    fig, axes = plt.subplots(1, n, figsize=(4.2 * n, 3.6), squeeze=False, sharey=True)
    for ax, panel in zip(axes[0], panels, strict=True):
        for i, (x, v) in enumerate(panel.demos):
            ax.plot(
                1e3 * x,
                1e3 * v,
                "--",
                color="tab:blue",
                lw=0.8,
                label="demonstrations" if i == 0 else None,
            )
        gx, gm, gv = panel.gmr
        sd = np.sqrt(np.maximum(gv, 0.0))
        ax.fill_between(
            1e3 * gx,
            1e3 * (gm - 2 * sd),
            1e3 * (gm + 2 * sd),
            color="tab:orange",
            alpha=0.25,
            lw=0,
            label="GMR ± 2σ",
        )
        ax.plot(
            1e3 * panel.imitation[0],
            1e3 * panel.imitation[1],
            "--",
            color="tab:red",
            lw=1.2,
            label="imitation",
        )
        ax.plot(
            1e3 * panel.reference[0],
            1e3 * panel.reference[1],
            color="black",
            lw=1.0,
            label="reference",
        )
        ax.set_title(panel.title)
        ax.set_xlabel("position [mm]")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("velocity [mm/s]")
    axes[0][0].legend(fontsize=7, loc="upper left")
    fig.suptitle(suptitle)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def box_figure(path: Path, groups: Mapping[str, Sequence[float]], ylabel: str, title: str) -> Path:
    """A box plot of one value per participant for each group (seed 003 Fig. 8)."""
    fig, ax = plt.subplots(figsize=(4.5, 3.8))
    names = list(groups)
    ax.boxplot([list(groups[k]) for k in names], tick_labels=names)
    for i, k in enumerate(names, start=1):
        ys = list(groups[k])
        ax.plot(np.full(len(ys), float(i)), ys, "o", color="tab:blue", alpha=0.6, ms=4)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def time_figure(
    path: Path,
    panels: Sequence[tuple[str, Sequence[tuple[F64, F64]], tuple[F64, F64, F64]]],
    suptitle: str,
) -> Path:
    """Position against time: demonstrations and the time-based GMR mean ± 2σ (seed 000)."""
    n = len(panels)
    fig, axes = plt.subplots(1, n, figsize=(4.2 * n, 3.4), squeeze=False, sharey=True)
    for ax, (title, demos, (t, mean, var)) in zip(axes[0], panels, strict=True):
        for i, (td, xd) in enumerate(demos):
            ax.plot(
                td,
                1e3 * xd,
                "--",
                color="tab:blue",
                lw=0.8,
                label="demonstrations" if i == 0 else None,
            )
        sd = np.sqrt(np.maximum(var, 0.0))
        ax.fill_between(
            t,
            1e3 * (mean - 2 * sd),
            1e3 * (mean + 2 * sd),
            color="tab:orange",
            alpha=0.3,
            lw=0,
            label="GMR ± 2σ",
        )
        ax.plot(t, 1e3 * mean, color="tab:orange", lw=1.2)
        ax.set_title(title)
        ax.set_xlabel("time since motion onset [s]")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("position [mm]")
    axes[0][0].legend(fontsize=7, loc="lower right")
    fig.suptitle(suptitle)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
