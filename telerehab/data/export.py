"""Export an episode to CSV: a header of column names, one row per tick, exact float64 values."""

from __future__ import annotations

import os
from pathlib import Path
from typing import IO

import numpy as np

from telerehab.data._fs import atomic_write
from telerehab.data.episode import Episode


def export_csv(episode: Episode, path: str | os.PathLike[str]) -> Path:
    """Write ``episode`` as CSV (atomically).

    The first line holds the column names (units in the names); every other line one row,
    each value printed with 17 significant digits (``%.17g``) so that it reads back bit-exact;
    NaN is ``nan``. ``pandas.read_csv(path)`` or
    ``numpy.loadtxt(path, delimiter=",", skiprows=1)`` reads it.

    Args:
        episode: a loaded episode.
        path: the CSV file to write (its folder must exist).

    Returns:
        The path written.

    Raises:
        OSError: the file cannot be written.
    """
    dest = Path(path)
    table = episode.table()

    def write(fh: IO[bytes]) -> None:
        np.savetxt(fh, table, fmt="%.17g", delimiter=",", header=",".join(episode.info.columns),
                   comments="", encoding="utf-8")

    atomic_write(dest, write)
    return dest
