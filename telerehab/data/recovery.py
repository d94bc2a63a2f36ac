"""Recovery of a dataset after a crash: what dead recorders and writers left is repaired.

A dead ``recording`` episode becomes ``recovered`` (its whole rows up to the first bad
timestamp) or ``incomplete``; temporary files and staging folders of dead writers go; a stale
index is rewritten. Run by :meth:`telerehab.data.Dataset.open`.
"""

from __future__ import annotations

import os
import shutil
import time
from collections.abc import Iterator
from pathlib import Path

from telerehab.data._fs import atomic_write_json, fsync_dir, remove_tmp_files, try_lock_exclusive
from telerehab.data.episode import META_FILE, RAW_FILE, read_raw, valid_prefix, write_signals
from telerehab.data.layout import (
    EPISODES_DIR,
    INDEX_FILE,
    STAGING_SUFFIX,
    derived_index,
    episode_folders,
    is_live,
    read_index,
    read_info,
    write_index,
)
from telerehab.data.meta import LOADABLE, EpisodeInfo, info_to_json
from telerehab.errors import DatasetError


def recover_dataset(root: Path) -> Iterator[str]:
    """Repair what dead writers left in the dataset ``root``; yield one sentence per repair.

    The caller holds the dataset lock exclusively. Finished episodes' data is never touched.
    """
    episodes_dir = root / EPISODES_DIR
    try:
        stale = read_index(root / INDEX_FILE) != derived_index(episodes_dir)
        why = "it was behind the episode folders"
    except DatasetError as exc:
        stale, why = True, str(exc)
    changed = False
    for p in remove_tmp_files(root):
        yield f"removed temporary file {p.name}"
    for entry in episodes_dir.iterdir():
        if entry.name.endswith(STAGING_SUFFIX) and entry.is_dir():
            shutil.rmtree(entry)
            yield f"removed {entry.name} (a recorder was killed while starting an episode)"
    for folder in episode_folders(episodes_dir):
        try:
            info = read_info(folder)
        except DatasetError:
            continue  # never guess: check() reports it
        if info.status == "recording":
            line = _recover_episode(folder, info)
            if line:
                changed = True
                yield line
        elif info.status in LOADABLE and (folder / RAW_FILE).exists() and not is_live(folder):
            (folder / RAW_FILE).unlink(missing_ok=True)  # finished; the npz is the record
            fsync_dir(folder)
            yield f"episode {info.episode_id}: removed the leftover {RAW_FILE}"
    if stale or changed:
        write_index(root)
    if stale:
        yield f"rewrote {INDEX_FILE} ({why})"


def _recover_episode(folder: Path, info: EpisodeInfo) -> str | None:
    """Recover one episode left ``recording``; None if its recorder is alive."""
    raw = folder / RAW_FILE
    try:
        fd = os.open(raw, os.O_RDONLY)
    except FileNotFoundError:
        fd = -1
    try:
        if fd >= 0 and not try_lock_exclusive(fd):
            return None  # a live recorder
        remove_tmp_files(folder)
        now = time.time()
        if fd < 0:
            reason = f"recorder stopped before finishing and {RAW_FILE} is missing"
            atomic_write_json(folder / META_FILE, info_to_json(info.replace(
                status="incomplete", rows=0, reason=reason, end_wall_time_s=now)))
            return f"episode {info.episode_id}: marked incomplete ({reason})"
        table, size = read_raw(raw, len(info.columns))
        n = valid_prefix(table[:, info.columns.index(info.time_column)])
        if n == 0:
            reason = (f"recorder stopped before finishing; no usable row in {RAW_FILE} "
                      f"({size} bytes)")
            atomic_write_json(folder / META_FILE, info_to_json(info.replace(
                status="incomplete", rows=0, reason=reason, end_wall_time_s=now)))
            return f"episode {info.episode_id}: marked incomplete ({reason})"
        reason = (f"recorder stopped before finishing (killed?); kept {n} whole rows with "
                  f"valid timestamps of {size} bytes in {RAW_FILE}")
        recovered = write_signals(folder, info, table[:n]).replace(
            status="recovered", reason=reason, end_wall_time_s=now)
        atomic_write_json(folder / META_FILE, info_to_json(recovered))
        raw.unlink()
        fsync_dir(folder)
        return f"episode {info.episode_id}: recovered {n} rows ({reason})"
    finally:
        if fd >= 0:
            os.close(fd)
