"""Training-data encodings: [position, velocity] (seed 003) and [time, position] (seed 000)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from telerehab.learning.errors import TrainingDataError


@dataclass(frozen=True, eq=False)
class EncodedDemos:
    """Demonstrations stacked into one training matrix.

    Attributes:
        data: rows of all demonstrations in order, shape (N, D), N = Σ lengths.
        dim_names: name of each column, length D.
        units: unit of each column, length D.
        lengths: number of rows contributed by each demonstration.
    """

    data: NDArray[np.float64]
    dim_names: tuple[str, ...]
    units: tuple[str, ...]
    lengths: tuple[int, ...]

    def demos(self) -> list[NDArray[np.float64]]:
        """The rows of each demonstration, as (T_i, D) views (for leave-one-demo-out)."""
        return np.split(self.data, np.cumsum(self.lengths)[:-1])


def _as_columns(a: ArrayLike, what: str, i: int) -> NDArray[np.float64]:
    arr = np.asarray(a, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2 or arr.shape[0] < 1:
        raise TrainingDataError(f"{what}[{i}] must have shape (T,) or (T, P), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise TrainingDataError(f"{what}[{i}] has non-finite values")
    return arr


def _names(base: str, p: int) -> tuple[str, ...]:
    return (base,) if p == 1 else tuple(f"{base}_{j}" for j in range(p))


def _stack(
    left: Sequence[ArrayLike], right: Sequence[ArrayLike], lname: str, rname: str
) -> tuple[list[NDArray[np.float64]], list[NDArray[np.float64]]]:
    if len(left) != len(right) or not left:
        raise TrainingDataError(
            f"need the same non-zero number of {lname} and {rname} arrays, got "
            f"{len(left)} and {len(right)}"
        )
    ls = [_as_columns(a, lname, i) for i, a in enumerate(left)]
    rs = [_as_columns(b, rname, i) for i, b in enumerate(right)]
    for i, (a, b) in enumerate(zip(ls, rs, strict=True)):
        if a.shape[0] != b.shape[0]:
            raise TrainingDataError(
                f"demonstration {i}: {lname} has {a.shape[0]} samples, {rname} {b.shape[0]}"
            )
    if len({a.shape[1] for a in ls}) != 1 or len({b.shape[1] for b in rs}) != 1:
        raise TrainingDataError(f"every demonstration must have the same {lname}/{rname} width")
    return ls, rs


def state_based(
    positions: Sequence[ArrayLike],
    velocities: Sequence[ArrayLike],
    *,
    position_unit: str = "m",
) -> EncodedDemos:
    """Rows ξ = [x, ẋ] from each demonstration's positions and velocities (seed 003, §V).

    Args:
        positions: per demonstration, shape (T_i,) or (T_i, P), in ``position_unit``.
        velocities: per demonstration, same shape as its positions, in ``position_unit``/s.
        position_unit: unit of the positions, e.g. ``"m"`` or ``"rad"``.

    Returns:
        Data (N, 2P) with columns ``position``…, ``velocity``… (suffixed _0, _1… when P > 1).

    Raises:
        TrainingDataError: mismatched counts, lengths or widths, or non-finite values.
    """
    xs, vs = _stack(positions, velocities, "positions", "velocities")
    p = xs[0].shape[1]
    data = np.concatenate([np.hstack([x, v]) for x, v in zip(xs, vs, strict=True)])
    return EncodedDemos(
        data=data,
        dim_names=_names("position", p) + _names("velocity", p),
        units=(position_unit,) * p + (f"{position_unit}/s",) * p,
        lengths=tuple(x.shape[0] for x in xs),
    )


def time_based(
    times_s: Sequence[ArrayLike],
    positions: Sequence[ArrayLike],
    *,
    position_unit: str = "m",
) -> EncodedDemos:
    """Rows ξ = [t, x] with t the time since each demonstration's first sample (seed 000, III-D).

    Args:
        times_s: per demonstration, sample timestamps, shape (T_i,), increasing, in [s]
            (the recorded sim or wall time; only differences matter).
        positions: per demonstration, shape (T_i,) or (T_i, P), in ``position_unit``.
        position_unit: unit of the positions.

    Returns:
        Data (N, 1 + P) with columns ``time`` [s] and ``position``….

    Raises:
        TrainingDataError: mismatched counts or lengths, timestamps not increasing, non-finite.
    """
    ts, xs = _stack(times_s, positions, "times_s", "positions")
    for i, t in enumerate(ts):
        if t.shape[1] != 1:
            raise TrainingDataError(f"times_s[{i}] must have shape (T,), got {t.shape}")
        if np.any(np.diff(t[:, 0]) <= 0.0):
            raise TrainingDataError(f"times_s[{i}] is not strictly increasing")
    p = xs[0].shape[1]
    data = np.concatenate([np.hstack([t - t[0], x]) for t, x in zip(ts, xs, strict=True)])
    return EncodedDemos(
        data=data,
        dim_names=("time",) + _names("position", p),
        units=("s",) + (position_unit,) * p,
        lengths=tuple(t.shape[0] for t in ts),
    )
