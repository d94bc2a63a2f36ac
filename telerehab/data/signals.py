"""Per-tick signal tables, preallocated so that recording costs a few item writes per tick."""

from __future__ import annotations

import json
import struct
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from telerehab.errors import DatasetError


class SignalTable:
    """A (ticks × columns) float64 table filled one row per tick.

    Args:
        columns: column names with units in them, e.g. ``("time_s", "force_n")``.
        capacity: rows allocated (the run's tick count); rows past it are dropped and counted.
    """

    def __init__(self, columns: tuple[str, ...], capacity: int) -> None:
        if len(set(columns)) != len(columns):
            raise DatasetError(f"SignalTable: duplicate column names in {columns}")
        self.columns = columns
        self.index = {name: i for i, name in enumerate(columns)}
        self.data: NDArray[np.float64] = np.full((max(capacity, 0), len(columns)), np.nan)
        self.rows = 0
        self.dropped = 0
        self._capacity = self.data.shape[0]
        # A row written as native float64s straight into the array's buffer (C-contiguous,
        # native byte order): one call, where numpy first inspects the tuple as a sequence.
        self._row_bytes = 8 * len(columns)
        self._pack_row = struct.Struct(f"={len(columns)}d").pack_into

    def __reduce__(self) -> tuple[Any, ...]:
        """Pickle the filled rows and the capacity (a table crosses to or from a worker process)."""
        filled = self.data[: self.rows].copy()
        return (_restored_table, (self.columns, filled, self._capacity, self.dropped))

    def append(self, values: tuple[float, ...]) -> None:
        """Write the next row (values in column order)."""
        rows = self.rows
        if rows >= self._capacity:
            self.dropped += 1
            return
        try:
            self._pack_row(self.data, rows * self._row_bytes, *values)  # type: ignore[arg-type]
        except (struct.error, TypeError):
            # Not a row of numbers struct takes (wrong length, None, ...): numpy's conversion
            # and errors, as before, on a clean row.
            self.data[rows] = np.nan
            self.data[rows] = values
        self.rows = rows + 1

    def column(self, name: str) -> NDArray[np.float64]:
        """The filled part of one column."""
        return self.data[: self.rows, self.index[name]]

    def save_npz(self, path: Path, meta: dict[str, Any]) -> None:
        """Write the filled rows as one array per column plus ``meta`` as JSON text.

        Plain ``numpy.load(path)`` reads it: every column is an array named after it and
        ``meta_json`` holds the metadata.
        """
        # The column views themselves (numpy writes a strided array in chunks): a copy would
        # double the table's memory at the end of a long session (measured: +288 MB, +70 %,
        # at the end of a 30-minute lockstep run, which the soak had taken for a leak).
        arrays = {name: self.column(name) for name in self.columns}
        arrays["meta_json"] = np.array(json.dumps(meta, sort_keys=True))
        tmp = path.with_suffix(".tmp.npz")
        np.savez(tmp, **arrays)  # type: ignore[arg-type]
        tmp.replace(path)


def _restored_table(
    columns: tuple[str, ...], filled: NDArray[np.float64], capacity: int, dropped: int
) -> SignalTable:
    """The table :meth:`SignalTable.__reduce__` pickled."""
    table = SignalTable(columns, capacity)
    table.data[: filled.shape[0]] = filled
    table.rows = filled.shape[0]
    table.dropped = dropped
    return table
