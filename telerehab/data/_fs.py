"""File-system primitives of the dataset: atomic replacement, directory fsync, advisory locks."""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

FILE_MODE = 0o644
TMP_SUFFIX = ".tmp"
"""Temporary files are ``.<final name>.<random>.tmp`` in the final file's folder."""


def fsync_dir(folder: Path) -> None:
    """Make a rename or a new entry in ``folder`` durable (best effort where unsupported)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return  # platform without directory handles; the rename itself is still atomic
    try:
        os.fsync(fd)
    except OSError:
        pass  # some filesystems refuse fsync on directories; durability is best effort there
    finally:
        os.close(fd)


def atomic_write(path: Path, write: Callable[[IO[bytes]], None]) -> str:
    """Write ``path`` so that a crash leaves the old file or the new one, never a mix.

    A temporary file in the same folder is written by ``write``, flushed, fsync'd, renamed over
    ``path`` and the folder fsync'd.

    Args:
        path: the destination.
        write: writes the whole content to the binary file object it is given.

    Returns:
        The SHA-256 (hex) of the bytes written.

    Raises:
        OSError: the file cannot be written; no temporary file is left behind.
    """
    tmp_name: str | None = None
    try:
        with tempfile.NamedTemporaryFile(
            dir=path.parent, prefix=f".{path.name}.", suffix=TMP_SUFFIX, delete=False
        ) as tmp:
            tmp_name = tmp.name
            os.fchmod(tmp.fileno(), FILE_MODE)  # mkstemp makes 0600; datasets are shared
            write(tmp)
            tmp.flush()
            os.fsync(tmp.fileno())
        with open(tmp_name, "rb") as fh:
            digest = hashlib.file_digest(fh, "sha256").hexdigest()
        os.replace(tmp_name, path)
        tmp_name = None
        fsync_dir(path.parent)
    finally:
        if tmp_name is not None:
            Path(tmp_name).unlink(missing_ok=True)
    return digest


def json_bytes(obj: Any) -> bytes:
    """Strict JSON (no NaN/Infinity), sorted keys, indented, UTF-8, newline-terminated."""
    return (json.dumps(obj, allow_nan=False, sort_keys=True, indent=2) + "\n").encode()


def atomic_write_json(path: Path, obj: Any) -> None:
    """Write ``obj`` as strict JSON with :func:`atomic_write`."""
    data = json_bytes(obj)

    def write(fh: IO[bytes]) -> None:
        fh.write(data)

    atomic_write(path, write)


def remove_tmp_files(folder: Path) -> list[Path]:
    """Delete the temporary files a killed writer left in ``folder``; return what was removed."""
    removed = []
    for p in folder.iterdir():
        if p.name.startswith(".") and p.name.endswith(TMP_SUFFIX) and p.is_file():
            p.unlink(missing_ok=True)
            removed.append(p)
    return removed


def try_lock_exclusive(fd: int) -> bool:
    """Take an exclusive ``flock`` on ``fd`` without waiting; False if another holder has it.

    ``flock`` locks belong to an open file description and vanish when the holder dies (even
    by SIGKILL), which is how a live recorder is told from a dead one.
    """
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return False
    return True


@contextmanager
def folder_lock(lock_path: Path, *, exclusive: bool) -> Iterator[None]:
    """Hold an advisory ``flock`` on ``lock_path`` (created if missing) for the block.

    Writers take it exclusive for a few milliseconds around each state change; readers that
    need a stable listing take it shared. On a read-only folder without the lock file the
    block runs unlocked (nobody can be writing there).
    """
    try:
        fd = os.open(lock_path, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError:
        try:
            fd = os.open(lock_path, os.O_RDONLY)
        except OSError:
            yield
            return
    try:
        fcntl.flock(fd, fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH)
        yield
    finally:
        os.close(fd)  # releases the lock
