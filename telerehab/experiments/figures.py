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


def seed_effect_figure(
    path: Path,
    seeds: Sequence[int],
    ratios: Sequence[float],
    ratio_ci95: tuple[float, float] | None,
    paper_ratio: float,
    p_values: Sequence[float | None],
) -> Path:
    """Per seed: the TMKT/RMKT variance ratio (mean and 95 % interval, paper) and the p-value."""
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(9.0, 3.6))
    xs = np.arange(len(seeds), dtype=float)
    ax.plot(xs, ratios, "o", color="tab:blue", label="per seed")
    mean = float(np.mean(ratios))
    ax.axhline(mean, color="tab:blue", lw=1.0, label=f"mean {mean:.2f}")
    if ratio_ci95 is not None:
        ax.axhspan(*ratio_ci95, color="tab:blue", alpha=0.15, lw=0, label="95 % interval")
    ax.axhline(paper_ratio, color="black", ls="--", lw=1.0, label=f"paper {paper_ratio:.2f}")
    ax.axhline(1.0, color="0.5", lw=0.8)
    ax.set_ylabel("TMKT / RMKT mean variance")
    ps = [np.nan if p is None else p for p in p_values]
    bx.semilogy(xs, ps, "o", color="tab:red")
    bx.axhline(0.05, color="black", ls="--", lw=1.0, label="p = 0.05")
    bx.set_ylabel("t-test p")
    for a in (ax, bx):
        a.set_xticks(xs, [str(s) for s in seeds])
        a.set_xlabel("seed")
        a.grid(alpha=0.3)
        a.legend(fontsize=7)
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


def components_figure(
    path: Path, positions_m: Sequence[F64], priors: F64, means_m: F64, variances_m2: F64
) -> Path:
    """The 1-D GMM over the grip position against the data (seed 002 Fig. 6), in mm."""
    fig, ax = plt.subplots(figsize=(7.0, 3.6))
    data = np.concatenate([np.asarray(x) for x in positions_m])
    ax.hist(1e3 * data, bins=120, density=True, color="0.8", label="demonstrations")
    grid = np.linspace(float(data.min()), float(data.max()), 600)
    total = np.zeros_like(grid)
    for i, (p, m, v) in enumerate(zip(priors, means_m, variances_m2, strict=True)):
        dens = p * np.exp(-0.5 * (grid - m) ** 2 / v) / np.sqrt(2 * np.pi * v) / 1e3
        total += dens
        ax.plot(1e3 * grid, dens, lw=1.0, label=f"k = {i + 1}" if i < 12 else None)
    ax.plot(1e3 * grid, total, "k", lw=1.2, label="mixture")
    ax.set_xlabel("grip position along the drawer [mm]")
    ax.set_ylabel("density [1/mm]")
    ax.legend(fontsize=6, ncol=4)
    ax.set_title("GMM over the demonstrated positions")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def assist_force_figure(path: Path, panels: Sequence[tuple[str, F64, F64, F64]]) -> Path:
    """Reproduced assistive force and component weights against time (seed 002 Fig. 7)."""
    fig, axes = plt.subplots(
        2, len(panels), figsize=(5.0 * len(panels), 5.0), squeeze=False, sharex=True
    )
    for j, (title, t, force, weights) in enumerate(panels):
        axes[0][j].plot(t, force, color="tab:green")
        axes[0][j].set_title(f"{title}: assistive force")
        axes[0][j].set_ylabel("f_T [N]")
        axes[0][j].grid(alpha=0.3)
        for i in range(weights.shape[1]):
            axes[1][j].plot(t, weights[:, i], lw=0.9, label=f"k = {i + 1}")
        axes[1][j].set_ylabel("weight w_i")
        axes[1][j].set_xlabel("time [s]")
        axes[1][j].grid(alpha=0.3)
    axes[1][0].legend(fontsize=6, ncol=4)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def net_force_figure(
    path: Path,
    grid_m: F64,
    curves: Sequence[tuple[str, F64, str]],
    *,
    ylabel: str = "net force [N]",
    title: str = "Net force profiles",
) -> Path:
    """Force against position: unassisted, therapist- and robot-assisted (seed 002 Fig. 8)."""
    fig, ax = plt.subplots(figsize=(7.0, 4.0))
    for label, force, style in curves:
        ax.plot(1e3 * grid_m, force, style, label=label, lw=1.2)
    ax.set_xlabel("grip position along the drawer [mm]")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def metrics_vs_delay_figure(
    path: Path,
    series: Mapping[str, tuple[str, Mapping[str, tuple[Sequence[float], Sequence[float]]]]],
) -> Path:
    """One panel per metric against the one-way delay, one line per setting."""
    n = len(series)
    cols = 3
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.2 * rows), squeeze=False)
    for ax, (label, lines) in zip(axes.flat, series.values(), strict=False):
        for setting, (delays, values) in lines.items():
            x = np.maximum(np.asarray(delays, dtype=float), 0.5)  # 0 ms drawn at 0.5 on log x
            ax.plot(x, values, "o-", label=setting, ms=3)
        ax.set_xscale("log")
        ax.set_xlabel("one-way delay [ms] (0 at 0.5)")
        ax.set_title(label, fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def contact_traces_figure(
    path: Path, traces: Sequence[tuple[str, F64, F64, F64, F64, F64]], title: str
) -> Path:
    """Slave and master positions and measured and rendered forces, per setting."""
    fig, axes = plt.subplots(
        2, len(traces), figsize=(5.5 * len(traces), 5.0), squeeze=False, sharex=True
    )
    for j, (setting, t, xs, xm, fs, fr) in enumerate(traces):
        axes[0][j].plot(t, 1e3 * xs, label="slave")
        axes[0][j].plot(t, 1e3 * xm, "--", label="master (command)")
        axes[0][j].set_title(f"{setting}: positions")
        axes[0][j].set_ylabel("[mm]")
        axes[0][j].legend(fontsize=7)
        axes[1][j].plot(t, fs, label="measured at the slave")
        axes[1][j].plot(t, fr, "--", label="rendered on the master")
        axes[1][j].set_ylabel("[N]")
        axes[1][j].set_xlabel("time [s]")
        axes[1][j].legend(fontsize=7)
        for ax in (axes[0][j], axes[1][j]):
            ax.grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
