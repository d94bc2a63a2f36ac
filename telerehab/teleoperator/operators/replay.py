"""Replay a recorded operator: its hand force, or its motion through a stiff hand."""

from __future__ import annotations

import bisect
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from telerehab.config.master import ReplayConfig, ReplayKind
from telerehab.errors import ConfigError, DatasetError
from telerehab.teleoperator.operators.base import Operator, OperatorView

F64 = NDArray[np.float64]

VALUE_KEYS: dict[ReplayKind, str] = {"force": "force_n", "motion": "position_m"}
"""The array holding the recorded values for each kind of replay (beside ``t_s``)."""


@dataclass(frozen=True, eq=False)
class Recording:
    """A recorded operator signal against time.

    Attributes:
        t_s: sample times, strictly increasing, shape (n,), n >= 2, in [s] (trial time).
        values: the hand force [N] (kind "force") or the hand position [m] (kind "motion"),
            shape (n,), task coordinates, positive opening.
        kind: what ``values`` holds.
        source: where it came from, for error messages.

    Raises:
        DatasetError: shapes differ or are not 1-D, fewer than two samples, a value is not
            finite, or the times are not strictly increasing; the message names the source.
    """

    t_s: F64
    values: F64
    kind: ReplayKind
    source: str = "<in memory>"

    def __post_init__(self) -> None:
        t = np.array(self.t_s, dtype=float)
        x = np.array(self.values, dtype=float)
        key = VALUE_KEYS[self.kind]
        if t.ndim != 1 or x.ndim != 1:
            raise DatasetError(
                f"{self.source}: t_s and {key} must be 1-D; got shapes {t.shape} and {x.shape}"
            )
        if t.shape != x.shape:
            raise DatasetError(
                f"{self.source}: t_s has {t.size} samples but {key} has {x.size}"
            )
        if t.size < 2:
            raise DatasetError(f"{self.source}: need at least 2 samples, got {t.size}")
        for name, arr in (("t_s", t), (key, x)):
            bad = np.flatnonzero(~np.isfinite(arr))
            if bad.size:
                raise DatasetError(
                    f"{self.source}: {name}[{bad[0]}] = {float(arr[bad[0]])!r}: must be finite"
                )
        steps = np.diff(t)
        if not np.all(steps > 0.0):
            i = int(np.flatnonzero(~(steps > 0.0))[0])
            raise DatasetError(
                f"{self.source}: t_s must be strictly increasing; t_s[{i}] = {float(t[i])!r}, "
                f"t_s[{i + 1}] = {float(t[i + 1])!r}"
            )
        t.flags.writeable = False
        x.flags.writeable = False
        object.__setattr__(self, "t_s", t)
        object.__setattr__(self, "values", x)


def load_recording(path: str | Path, kind: ReplayKind) -> Recording:
    """Read a recording from an ``.npz`` file with arrays ``t_s`` and ``force_n``/``position_m``.

    Args:
        path: the file (read without pickle).
        kind: which values to read: "force" reads ``force_n``, "motion" reads ``position_m``.

    Raises:
        DatasetError: the file is missing, not an npz archive, lacks an array (the message lists
            the arrays it has), or the arrays fail `Recording`'s checks.
    """
    p = Path(path)
    key = VALUE_KEYS[kind]
    try:
        with np.load(p, allow_pickle=False) as npz:
            arrays = {name: np.asarray(npz[name]) for name in npz.files}
    except FileNotFoundError:
        raise DatasetError(f"{p}: recording not found") from None
    except (zipfile.BadZipFile, ValueError, OSError) as exc:
        raise DatasetError(f"{p}: not a readable .npz archive: {exc}") from None
    missing = [k for k in ("t_s", key) if k not in arrays]
    if missing:
        raise DatasetError(
            f"{p}: no array {missing[0]!r} for a {kind} replay; it has {sorted(arrays)}"
        )
    t, x = arrays["t_s"], arrays[key]
    return Recording(t, x, kind, str(p))


class ReplayOperator(Operator):
    """Replays a recording as the hand on the handle.

    Force replay: F(t) is the recorded force linearly interpolated at the view's time, 0 before
    the first and after the last sample (the hand is not there). Motion replay: the hand is a
    stiff spring–damper pulling the handle along the recorded path,
    F = K·(x_rec(t) − x_h) + B·(ẋ_rec(t) − v_h), x_rec interpolated linearly, ẋ_rec the slope
    of the current sample interval, and the ends held at rest. Either is clipped to
    ±``max_force_n``. Recording times are trial times (the view's ``time_s``), not shifted.

    Args:
        recording: the recorded signal.
        cfg: the replay settings (gains and force clip; ``cfg.kind`` must match the recording).

    Raises:
        ConfigError: ``cfg.kind`` differs from ``recording.kind``.
    """

    def __init__(self, recording: Recording, cfg: ReplayConfig) -> None:
        if cfg.kind != recording.kind:
            raise ConfigError(
                f"replay.kind = {cfg.kind!r}: the recording {recording.source} holds "
                f"{recording.kind!r} data"
            )
        self.recording = recording
        self.cfg = cfg
        self._t = [float(v) for v in recording.t_s]
        self._x = [float(v) for v in recording.values]
        self._motion = recording.kind == "motion"

    def reset(self) -> None:
        """Nothing to forget: a replay depends only on the time."""

    def _interp(self, t_s: float) -> tuple[float, float]:
        """Recorded value and its slope at ``t_s`` (ends held, slope 0 outside)."""
        ts, xs = self._t, self._x
        if t_s <= ts[0]:
            return xs[0], 0.0
        if t_s >= ts[-1]:
            return xs[-1], 0.0
        i = bisect.bisect_right(ts, t_s) - 1
        slope = (xs[i + 1] - xs[i]) / (ts[i + 1] - ts[i])
        return xs[i] + slope * (t_s - ts[i]), slope

    def hand_force_n(self, view: OperatorView) -> float:
        """The replayed hand force at ``view.time_s``, in [N]."""
        t = view.time_s
        if self._motion:
            x, v = self._interp(t)
            cfg = self.cfg
            force = cfg.stiffness_n_m * (x - view.handle_position_m) + cfg.damping_n_s_m * (
                v - view.handle_velocity_m_s
            )
        elif t < self._t[0] or t > self._t[-1]:
            force = 0.0
        else:
            force = self._interp(t)[0]
        lim = self.cfg.max_force_n
        return lim if force > lim else (-lim if force < -lim else force)
