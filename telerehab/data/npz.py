"""Loading an ``.npz`` of plain arrays safely, for episodes and model files alike.

Never unpickles; checks the member names before reading any array; turns whatever numpy or
zipfile raise on a damaged archive into one error of the caller's class whose message starts
with the file name and says what is wrong.
"""

from __future__ import annotations

import io
import struct
import zipfile
import zlib
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

from telerehab.errors import TelerehabError

PARSE_ERRORS: Final[tuple[type[BaseException], ...]] = (
    OSError,
    EOFError,
    ValueError,
    KeyError,
    IndexError,
    TypeError,
    OverflowError,
    MemoryError,
    NotImplementedError,
    RuntimeError,
    zipfile.BadZipFile,
    zipfile.LargeZipFile,
    zlib.error,
    struct.error,
    UnicodeError,
)
"""What numpy and zipfile raise on a damaged archive; caught only around parsing."""

NamesProblem = Callable[[list[str], list[str]], str | None]
"""Given the missing and the unexpected member names, the problem in words (None: fine)."""


def load_npz(
    path: Path,
    keys: Sequence[str],
    error: type[TelerehabError],
    names_problem: NamesProblem,
    *,
    noun: str,
    data: bytes | None = None,
    max_member_bytes: int | None = None,
) -> dict[str, NDArray[Any]]:
    """Read the arrays ``keys`` of an ``.npz`` that must hold exactly those members.

    Args:
        path: the file (read unless ``data`` is given; always the name in messages).
        keys: the member names, in the order of the returned dict.
        error: the exception class to raise.
        names_problem: says what is wrong with the member names, if anything.
        noun: what the file is, in messages ("no such {noun}", "corrupt or truncated {noun}").
        data: the file's bytes, when the caller has already read (and checked) them.
        max_member_bytes: refuse a member declaring more bytes, before decompressing it.

    Returns:
        The arrays by name.

    Raises:
        TelerehabError: (of class ``error``) the first problem, after ``"{path}: "``.
    """
    try:
        with io.BytesIO(data) if data is not None else path.open("rb") as fh:
            loaded = np.load(fh, allow_pickle=False)
            if not isinstance(loaded, np.lib.npyio.NpzFile):
                raise error(f"{path}: not an .npz archive (a bare .npy array)")
            with loaded as npz:
                names = set(npz.files)
                problem = names_problem(
                    [k for k in keys if k not in names], sorted(names - set(keys))
                )
                if problem is not None:
                    raise error(f"{path}: {problem}")
                if max_member_bytes is not None:
                    _check_sizes(path, npz, error, max_member_bytes)
                return {k: npz[k] for k in keys}
    except TelerehabError:
        raise
    except FileNotFoundError as exc:
        raise error(f"{path}: no such {noun}") from exc
    except PARSE_ERRORS as exc:
        raise error(f"{path}: corrupt or truncated {noun} ({type(exc).__name__}: {exc})") from exc


def _check_sizes(
    path: Path, npz: np.lib.npyio.NpzFile, error: type[TelerehabError], limit: int
) -> None:
    archive = npz.zip
    if archive is None:
        raise error(f"{path}: archive is closed")
    for info in archive.infolist():
        if info.file_size > limit:
            raise error(
                f"{path}: member {info.filename} declares {info.file_size} bytes (limit {limit})"
            )
