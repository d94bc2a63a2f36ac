"""One loaded episode (metadata plus column arrays) and the episode file readers and writers."""

from __future__ import annotations

import hashlib
import io
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any, Final

import numpy as np
from numpy.typing import NDArray

from telerehab.data._fs import atomic_write
from telerehab.data.meta import EpisodeInfo
from telerehab.data.npz import load_npz
from telerehab.errors import DatasetError

META_FILE: Final = "meta.json"
DATA_FILE: Final = "signals.npz"
RAW_FILE: Final = "signals.f64"
RAW_DTYPE: Final = np.dtype("<f8")
"""Raw rows: little-endian IEEE-754 float64, row-major, no header."""


@dataclass(frozen=True)
class Episode:
    """A loaded, validated episode.

    Attributes:
        info: its ``meta.json``.
        signals: one read-only float64 array of shape (rows,) per column, in column order.
    """

    info: EpisodeInfo
    signals: dict[str, NDArray[np.float64]]

    @property
    def rows(self) -> int:
        """Number of rows (ticks)."""
        return self.info.rows

    @property
    def time_s(self) -> NDArray[np.float64]:
        """The time column [s], shape (rows,), finite and strictly increasing."""
        return self.signals[self.info.time_column]

    def column(self, name: str) -> NDArray[np.float64]:
        """One column, shape (rows,).

        Raises:
            DatasetError: no such column (the message lists the available ones).
        """
        try:
            return self.signals[name]
        except KeyError:
            raise DatasetError(
                f"episode {self.info.episode_id} has no column {name!r}; "
                f"available: {', '.join(self.info.columns)}"
            ) from None

    def table(self) -> NDArray[np.float64]:
        """All columns side by side, shape (rows, columns), in column order (a copy)."""
        return np.stack([self.signals[c] for c in self.info.columns], axis=1)


def time_problem(t: NDArray[np.float64]) -> tuple[int, str] | None:
    """The first row where a time column is not finite or does not strictly increase.

    Args:
        t: the time column [s], shape (rows,).

    Returns:
        ``(row, description)`` of the first bad row, or None if the column is valid.
    """
    n = valid_prefix(t)
    if n == t.shape[0]:
        return None
    if not np.isfinite(t[n]):
        return n, f"is not finite at row {n} ({t[n]!r})"
    return n, f"does not increase strictly at row {n} ({t[n - 1]!r} then {t[n]!r})"


def valid_prefix(t: NDArray[np.float64]) -> int:
    """Length of the longest prefix of ``t`` that is finite and strictly increasing.

    Args:
        t: a time column [s], shape (rows,).
    """
    bad = ~np.isfinite(t)
    if t.shape[0] > 1:
        bad[1:] |= ~(t[1:] > t[:-1])  # NaN compares False, so NaN is bad here too
    return int(np.argmax(bad)) if bad.any() else int(t.shape[0])


def write_npz(fh: IO[bytes], arrays: dict[str, NDArray[np.float64]]) -> None:
    """Write ``arrays`` as an uncompressed ``.npz`` (what ``numpy.savez`` writes).

    Written member by member, so that any identifier is a valid column name (``numpy.savez``
    reserves ``file`` and ``allow_pickle``).
    """
    with zipfile.ZipFile(fh, mode="w", compression=zipfile.ZIP_STORED, allowZip64=True) as zf:
        for name, array in arrays.items():
            with zf.open(f"{name}.npy", mode="w", force_zip64=True) as member:
                np.lib.format.write_array(member, np.ascontiguousarray(array), allow_pickle=False)


def write_signals(folder: Path, info: EpisodeInfo, table: NDArray[np.float64]) -> EpisodeInfo:
    """Write ``signals.npz`` atomically from a (rows, columns) table; return the updated info.

    Args:
        folder: the episode folder.
        info: the episode's info (columns, time column).
        table: the rows, shape (rows, columns), rows >= 1, time column already validated.

    Returns:
        ``info`` with rows, first/last time, data_bytes and sha256 set (status unchanged).

    Raises:
        OSError: the file cannot be written.
    """
    arrays = {name: table[:, j] for j, name in enumerate(info.columns)}
    path = folder / DATA_FILE
    digest = atomic_write(path, lambda fh: write_npz(fh, arrays))
    t = table[:, info.columns.index(info.time_column)]
    return info.replace(
        rows=int(table.shape[0]),
        first_time_s=float(t[0]),
        last_time_s=float(t[-1]),
        data_bytes=path.stat().st_size,
        sha256=digest,
    )


def read_raw(path: Path, n_columns: int) -> tuple[NDArray[np.float64], int]:
    """The whole rows of a raw ``signals.f64`` file.

    Args:
        path: the raw file.
        n_columns: columns per row.

    Returns:
        ``(table, size_bytes)``: the whole rows, shape (rows, n_columns), and the file size (a
        trailing partial row is left out of the table).

    Raises:
        OSError: the file cannot be read.
    """
    with path.open("rb") as fh:
        size = fh.seek(0, io.SEEK_END)
        fh.seek(0)
        rows = size // (RAW_DTYPE.itemsize * n_columns)
        flat = np.fromfile(fh, dtype=RAW_DTYPE, count=rows * n_columns)
    return flat.reshape(rows, n_columns).astype(np.float64, copy=False), size


def read_signals(folder: Path, info: EpisodeInfo) -> dict[str, NDArray[np.float64]]:
    """Read and validate an episode's ``signals.npz`` against its ``meta.json``.

    Checks, in order: the file exists, its size and SHA-256 match ``meta.json``, it parses as an
    ``.npz`` of exactly the columns, each a float64 array of shape (rows,), and the time column
    is finite and strictly increasing.

    Raises:
        DatasetError: the first failed check, naming the file and the problem.
    """
    path = folder / DATA_FILE
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise DatasetError(f"{path}: missing (meta.json says {info.status!r})") from None
    except OSError as exc:
        raise DatasetError(f"{path}: cannot read: {exc}") from exc
    if len(data) != info.data_bytes:
        raise DatasetError(
            f"{path}: truncated or extended: {len(data)} bytes, meta.json says {info.data_bytes}"
        )
    digest = hashlib.sha256(data).hexdigest()
    if digest != info.sha256:
        raise DatasetError(
            f"{path}: checksum mismatch (sha256 {digest[:12]}…, meta.json says "
            f"{(info.sha256 or '')[:12]}…): the file was modified or damaged"
        )
    arrays = _parse_npz(path, data, info)
    for name in info.columns:
        a = arrays[name]
        if a.dtype != np.float64 or a.shape != (info.rows,):
            raise DatasetError(
                f"{path}: column {name!r} is {a.dtype} with shape {a.shape}; "
                f"expected float64 with shape ({info.rows},)"
            )
        a.setflags(write=False)
    bad = time_problem(arrays[info.time_column])
    if bad is not None:
        raise DatasetError(f"{path}: time column {info.time_column!r} {bad[1]}")
    return {name: arrays[name] for name in info.columns}


def _parse_npz(path: Path, data: bytes, info: EpisodeInfo) -> dict[str, NDArray[Any]]:
    return load_npz(path, info.columns, DatasetError, _columns_problem, noun=".npz", data=data)


def _columns_problem(missing: list[str], extra: list[str]) -> str | None:
    if not missing and not extra:
        return None
    return (
        "columns do not match meta.json"
        + (f"; missing {', '.join(missing)}" if missing else "")
        + (f"; unexpected {', '.join(extra)}" if extra else "")
    )
