"""Stability judged from the physics: a channel energy audit, oscillation, the guard's activity.

Everything here reads the raw signals a trial recorded — the wrist force and the slave's
velocity, the master's rendered force and the handle's velocity, the safety layer's force and
speed flags — and never the passivity observers' or controllers' numbers, so a controller
cannot pass its own test. The rule, its thresholds and the runs that set them:
docs/stability.md.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Final

import numpy as np
from numpy.typing import NDArray

F64 = NDArray[np.float64]

ENERGY_GENERATED_J: Final = 0.014
"""Unstable when the channel gave out this much more energy than it took in [J].

The geometric mean of a known stable and a known unstable case (docs/stability.md)."""
OSCILLATION_N: Final = 3.5
"""Unstable when the force holds a spectral line this tall [N] (1 Hz and up); set as above."""
PHYSICS_REASONS: Final = ("energy", "oscillation", "force limit")
"""The reasons that come from the physics; ``guard`` says the guard held the point."""
OSCILLATION_WINDOW_S: Final = 4.0
"""Length of one spectral window [s]: a line must last this long to count at full height."""
OSCILLATION_HOP_S: Final = 1.0
OSCILLATION_MIN_HZ: Final = 1.0
"""Below this the force follows the therapist's own motion."""


@dataclass(frozen=True, slots=True)
class TrialSignals:
    """The raw signals of one trial that the judgement reads, one entry per tick.

    Attributes:
        dt_s: the tick [s].
        slave_force_n: the wrist sensor's force on the slave along the task axis (positive
            opening) [N], as measured, before any filter.
        slave_velocity_m_s: the slave's grip velocity along the axis [m/s].
        master_force_n: the force the master's motors rendered on the handle [N].
        master_velocity_m_s: the handle's velocity [m/s].
        force_limit: 1 at ticks at which the safety layer's force limit acted, else 0.
        speed_limit: 1 at ticks at which its speed limit acted, else 0.
        power_gain: force_scale / position_scale of the reflection: the master's port power
            is divided by it, so an ideal channel moves the same power through both ports.
    """

    dt_s: float
    slave_force_n: F64
    slave_velocity_m_s: F64
    master_force_n: F64
    master_velocity_m_s: F64
    force_limit: F64
    speed_limit: F64
    power_gain: float = 1.0

    @classmethod
    def from_columns(
        cls, columns: Mapping[str, F64], dt_s: float, slave: str, master: str,
        power_gain: float = 1.0,
    ) -> TrialSignals:
        """A trial's signals from its recorded columns, the slave's and the master's prefixed.

        A TMKT episode names them ``force_n`` / ``master_rendered_force_n`` (prefixes ``""``
        and ``"master_"``), the sweep's contact trial ``slave_force_n`` / ``master_…``.
        """
        def col(name: str) -> F64:
            return np.asarray(columns[name], dtype=np.float64)

        return cls(
            dt_s=dt_s,
            slave_force_n=col(f"{slave}force_n"),
            slave_velocity_m_s=col(f"{slave}sd_m_s"),
            master_force_n=col(f"{master}rendered_force_n"),
            master_velocity_m_s=col(f"{master}handle_m_s"),
            force_limit=col(f"{slave}force_limit_active"),
            speed_limit=col(f"{slave}speed_limit_active"),
            power_gain=power_gain,
        )


def channel_energy_j(trial: TrialSignals) -> F64:
    """W(t): the energy the channel gave out at both ports minus what it took in, so far [J].

    At the slave the robot delivers −F_e·v_s to the environment (F_e is the environment's force
    on the grip); at the master the motors deliver F_r·v_h to the handle (scaled by the power
    gain). A passive channel starting at rest has W(t) ≤ 0 at every tick; ``W[0]`` is 0.
    """
    n = min(trial.slave_force_n.size, trial.master_force_n.size)
    out_w = (
        trial.master_force_n[:n] * trial.master_velocity_m_s[:n] / trial.power_gain
        - trial.slave_force_n[:n] * trial.slave_velocity_m_s[:n]
    )
    out_w = np.where(np.isfinite(out_w), out_w, 0.0)
    return np.concatenate(([0.0], np.cumsum(trial.dt_s * out_w)))


def energy_generated_j(trial: TrialSignals) -> float:
    """The most energy the channel had created at any tick: max over t of W(t) (≥ 0) [J]."""
    return float(channel_energy_j(trial).max())


def oscillation(force_n: F64, dt_s: float) -> tuple[float, float]:
    """The most prominent spectral line of the force over the whole trial: (amplitude [N], [Hz]).

    Sliding detrended Hann windows; a line's height is its sinusoid's amplitude minus the
    spectrum's level beside it, and only local maxima count. Why: a limit cycle is one line
    whatever caps its amplitude, while a step (impact, friction breaking away) falls smoothly
    with frequency and an impact's ringing fades and spreads (docs/stability.md).
    """
    f = np.asarray(force_n, dtype=np.float64)
    f = f[np.isfinite(f)]
    n_win = min(round(OSCILLATION_WINDOW_S / dt_s), f.size)
    if n_win < 64:
        return 0.0, 0.0
    hop = max(1, round(OSCILLATION_HOP_S / dt_s))
    starts = np.arange(0, f.size - n_win + 1, hop)
    frames = np.lib.stride_tricks.sliding_window_view(f, n_win)[starts]
    tc = np.arange(n_win, dtype=np.float64)
    tc -= tc.mean()
    centred = frames - frames.mean(axis=1, keepdims=True)
    slope = centred @ tc / float(tc @ tc)
    resid = centred - slope[:, None] * tc[None, :]
    window = np.hanning(n_win)
    amp = 2.0 * np.abs(np.fft.rfft(resid * window, axis=1)) / float(window.sum())
    freqs = np.fft.rfftfreq(n_win, dt_s)
    best, best_hz = 0.0, 0.0
    n_bins = freqs.size
    for k in np.flatnonzero(freqs >= OSCILLATION_MIN_HZ):
        if k - _SIDE[0] < 1 or k + _SIDE[1] >= n_bins:
            continue  # no spectrum on one side to stand out from (DC excluded)
        line = amp[:, k]
        peak = line >= amp[:, k - 2 : k + 3].max(axis=1)
        left = np.median(amp[:, max(1, k - _SIDE[1]) : k - _SIDE[0] + 1], axis=1)
        right = np.median(amp[:, k + _SIDE[0] : k + _SIDE[1] + 1], axis=1)
        height = np.where(peak, line - np.maximum(left, right), 0.0)
        i = int(np.argmax(height))
        if height[i] > best:
            best, best_hz = float(height[i]), float(freqs[k])
    return best, best_hz


_SIDE: Final = (3, 8)
"""The bins beside a line that give the spectrum's level there (nearest, farthest)."""


@dataclass(frozen=True, slots=True)
class Verdict:
    """The judgement of one or more trials and its figures.

    Attributes:
        channel_energy_generated_j: the largest W(t) of any trial [J].
        oscillation_n: the tallest spectral line of the force in any trial [N].
        oscillation_hz: its frequency [Hz].
        guard_active_ticks: ticks at which the force or the speed limit acted, all trials.
        force_limit_ticks: ticks at the force limit.
        speed_limit_ticks: ticks at the speed limit.
        peak_force_n: the largest |wrist force| [N].
        reasons: why not stable (``energy``, ``oscillation``, ``guard``, ``force limit``);
            empty when stable.
    """

    channel_energy_generated_j: float
    oscillation_n: float
    oscillation_hz: float
    guard_active_ticks: int
    force_limit_ticks: int
    speed_limit_ticks: int
    peak_force_n: float
    reasons: tuple[str, ...]

    @property
    def stable(self) -> bool:
        """Stable: no energy created, no oscillation, the guard never acted, under the limit."""
        return not self.reasons

    def as_row(self, prefix: str = "") -> dict[str, float | int | bool | list[str]]:
        """The figures as report-row entries, keys prefixed."""
        return {
            f"{prefix}stable": self.stable,
            f"{prefix}unstable_reasons": list(self.reasons),
            f"{prefix}channel_energy_generated_j": self.channel_energy_generated_j,
            f"{prefix}oscillation_n": self.oscillation_n,
            f"{prefix}oscillation_hz": self.oscillation_hz,
            f"{prefix}guard_active_ticks": self.guard_active_ticks,
            f"{prefix}force_limit_ticks": self.force_limit_ticks,
            f"{prefix}speed_limit_ticks": self.speed_limit_ticks,
            f"{prefix}peak_force_n": self.peak_force_n,
        }


def judge(trials: Iterable[TrialSignals], force_limit_n: float) -> Verdict:
    """Judge trials together: unstable if any created energy, oscillated or met the guard.

    Args:
        trials: the trials (each starts at rest; the energy audit restarts with each).
        force_limit_n: the slave's force limit [N].

    Returns:
        The verdict; with no trial, stable with all figures 0.
    """
    energy, osc, osc_hz, peak = 0.0, 0.0, 0.0, 0.0
    force_ticks = speed_ticks = guard_ticks = 0
    for trial in trials:
        energy = max(energy, energy_generated_j(trial))
        amp, hz = oscillation(trial.slave_force_n, trial.dt_s)
        if amp > osc:
            osc, osc_hz = amp, hz
        f_hit = trial.force_limit > 0.0
        s_hit = trial.speed_limit > 0.0
        force_ticks += int(np.count_nonzero(f_hit))
        speed_ticks += int(np.count_nonzero(s_hit))
        guard_ticks += int(np.count_nonzero(f_hit | s_hit))
        finite = trial.slave_force_n[np.isfinite(trial.slave_force_n)]
        if finite.size:
            peak = max(peak, float(np.abs(finite).max()))
    reasons = []
    if energy > ENERGY_GENERATED_J:
        reasons.append("energy")
    if osc > OSCILLATION_N:
        reasons.append("oscillation")
    if guard_ticks > 0:
        reasons.append("guard")
    if peak >= force_limit_n:
        reasons.append("force limit")
    return Verdict(
        channel_energy_generated_j=energy,
        oscillation_n=osc,
        oscillation_hz=osc_hz,
        guard_active_ticks=guard_ticks,
        force_limit_ticks=force_ticks,
        speed_limit_ticks=speed_ticks,
        peak_force_n=peak,
        reasons=tuple(reasons),
    )


RULE: Final = (
    "stable only if, over the whole point (every demonstration and the stiff-contact trial), "
    "from the raw recorded signals alone: the channel never gave out more than "
    f"{ENERGY_GENERATED_J:g} J beyond what it took in (W(t) = ∫ F_r·v_h − F_e·v_s dt, the "
    "master's rendered force times the handle's velocity and the raw wrist force times the "
    "slave's velocity, restarted with each trial); the wrist force holds no spectral line "
    f"above {OSCILLATION_N:g} N at {OSCILLATION_MIN_HZ:g} Hz or more "
    f"({OSCILLATION_WINDOW_S:g} s detrended Hann windows every {OSCILLATION_HOP_S:g} s, the "
    "line's height above the spectrum beside it); the "
    "safety layer's force and speed limits never acted; and the force stayed under the limit. "
    "Thresholds: docs/stability.md"
)
"""The rule in words, for the report."""
