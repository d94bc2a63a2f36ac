"""Dataset: a folder of episodes with an index, crash-safe recording, recovery and checks.

The episode folders are the truth and ``index.json`` is derived; every change writes the
episode's ``meta.json`` first, then the index, each atomically, so a kill never leaves a torn
file. The format and the design of its crash safety: ``docs/data.md``. POSIX only
(``fcntl.flock``); use a local filesystem.
"""

from __future__ import annotations

import logging
import math
import os
import shutil
import time
from contextlib import AbstractContextManager
from pathlib import Path
from typing import Any

from telerehab import __version__
from telerehab.data._fs import atomic_write_json, folder_lock, fsync_dir, try_lock_exclusive
from telerehab.data.check import Problem, check_dataset
from telerehab.data.episode import META_FILE, RAW_FILE, Episode, read_signals
from telerehab.data.layout import (
    DATASET_FILE,
    DATASET_FORMAT,
    EPISODES_DIR,
    FORMAT_VERSION,
    INDEX_FILE,
    LOCK_FILE,
    STAGING_SUFFIX,
    check_dataset_json,
    episode_folders,
    index_entry,
    index_json,
    read_index,
    read_info,
    write_index,
)
from telerehab.data.meta import (
    LOADABLE,
    EpisodeInfo,
    EpisodeMeta,
    info_to_json,
    is_episode_id,
    validate_columns,
)
from telerehab.data.recorder import DEFAULT_FLUSH_INTERVAL_S, DEFAULT_N_BUFFERS, EpisodeRecorder
from telerehab.data.recovery import recover_dataset
from telerehab.errors import DatasetError

log = logging.getLogger(__name__)


class Dataset:
    """A dataset folder. Make one with :meth:`create` or :meth:`open`, not the constructor.

    Attributes:
        root: the dataset folder.
        repairs: what :meth:`open` recovered or repaired, one sentence each.
    """

    def __init__(self, root: Path, repairs: tuple[str, ...] = ()) -> None:
        self.root = root
        self.repairs = repairs

    def __repr__(self) -> str:
        return f"Dataset({str(self.root)!r})"

    # -- paths --------------------------------------------------------------------------------

    @property
    def episodes_dir(self) -> Path:
        """The folder holding one sub-folder per episode."""
        return self.root / EPISODES_DIR

    def episode_dir(self, episode_id: str) -> Path:
        """The folder of one episode (which may not exist)."""
        return self.episodes_dir / episode_id

    def _lock(self, *, exclusive: bool) -> AbstractContextManager[None]:
        return folder_lock(self.root / LOCK_FILE, exclusive=exclusive)

    # -- creating and opening -----------------------------------------------------------------

    @classmethod
    def create(cls, path: str | os.PathLike[str], *, exist_ok: bool = False) -> Dataset:
        """Make a new, empty dataset folder (parents included).

        Args:
            path: the folder; it must not exist, be empty, or (with ``exist_ok``) already be a
                dataset, which is then opened with recovery.
            exist_ok: open an existing dataset instead of refusing it.

        Raises:
            DatasetError: the folder is a dataset (without ``exist_ok``) or holds other files.
        """
        root = Path(path)
        if (root / DATASET_FILE).exists():
            if exist_ok:
                return cls.open(root)
            raise DatasetError(f"{root}: already a dataset ({DATASET_FILE} exists)")
        skeleton = {EPISODES_DIR, INDEX_FILE, LOCK_FILE}  # what a create killed midway leaves
        if root.exists():
            if not root.is_dir():
                raise DatasetError(f"{root}: exists and is not a folder")
            others = sorted(
                p.name for p in root.iterdir() if p.name not in skeleton and p.name[0] != "."
            )
            if others or any((root / EPISODES_DIR).glob("*")):
                raise DatasetError(
                    f"{root}: not empty and not a dataset (holds {', '.join(others) or 'episodes'})"
                )
        try:
            (root / EPISODES_DIR).mkdir(parents=True, exist_ok=True)
            (root / LOCK_FILE).touch()
            atomic_write_json(root / INDEX_FILE, index_json([]))
            atomic_write_json(  # last: its presence makes the folder a dataset
                root / DATASET_FILE,
                {
                    "format": DATASET_FORMAT,
                    "format_version": FORMAT_VERSION,
                    "created_wall_time_s": time.time(),
                    "software_version": __version__,
                },
            )
            fsync_dir(root.parent)
        except OSError as exc:
            raise DatasetError(f"{root}: cannot create dataset: {exc}") from exc
        return cls(root)

    @classmethod
    def open(cls, path: str | os.PathLike[str], *, recover: bool = True) -> Dataset:
        """Open a dataset; with ``recover``, first repair what dead recorders left.

        Recovery turns every episode left ``recording`` by a recorder that is no longer running
        into ``recovered`` (its whole rows up to the first bad timestamp, as ``signals.npz``) or
        ``incomplete`` (no usable row), removes dead writers' temporary files and staging
        folders and rewrites ``index.json`` if it disagrees with the folders. Finished episodes
        are never modified. Live recordings (another process, or this one) are left alone.

        Args:
            path: the dataset folder.
            recover: False opens read-only (nothing is written; see :meth:`check`).

        Raises:
            DatasetError: not a dataset, or ``dataset.json`` is invalid.
        """
        root = Path(path)
        if not root.is_dir():
            raise DatasetError(f"{root}: no such dataset folder")
        check_dataset_json(root / DATASET_FILE)
        if not (root / EPISODES_DIR).is_dir():
            raise DatasetError(f"{root / EPISODES_DIR}: missing (every dataset has this folder)")
        dataset = cls(root)
        if recover:
            try:
                with dataset._lock(exclusive=True):
                    dataset.repairs = tuple(recover_dataset(root))
            except OSError as exc:
                raise DatasetError(f"{root}: cannot recover: {exc}") from exc
            for line in dataset.repairs:
                log.warning("%s: %s", root, line)
        return dataset

    # -- reading ------------------------------------------------------------------------------

    def _episode_folders(self) -> list[Path]:
        return episode_folders(self.episodes_dir)

    def episode_ids(self) -> list[str]:
        """Ids of every episode folder, in order."""
        return [p.name for p in self._episode_folders()]

    def episodes(self) -> list[EpisodeInfo]:
        """Every episode's ``meta.json``, in id order.

        Raises:
            DatasetError: a ``meta.json`` is missing or invalid (named in the message).
        """
        return [read_info(folder) for folder in self._episode_folders()]

    def info(self, episode_id: str) -> EpisodeInfo:
        """One episode's ``meta.json``.

        Args:
            episode_id: the folder name; a shorter number is zero-padded (``"7"``: ``000007``).

        Raises:
            DatasetError: no such episode (the message lists the ids), or invalid ``meta.json``.
        """
        if episode_id.isdecimal() and episode_id.isascii() and len(episode_id) < 6:
            episode_id = f"{int(episode_id):06d}"
        folder = self.episode_dir(episode_id)
        if not is_episode_id(episode_id) or not folder.is_dir():
            ids = self.episode_ids()
            shown = ", ".join(ids[:20]) + (", …" if len(ids) > 20 else "")
            raise DatasetError(
                f"{self.root}: no episode {episode_id!r}; available: {shown or 'none'}"
            )
        return read_info(folder)

    def load(self, episode_id: str) -> Episode:
        """Load and validate one ``complete`` or ``recovered`` episode.

        Raises:
            DatasetError: no such episode; it is ``recording`` or ``incomplete``; its
                ``meta.json`` or ``signals.npz`` is missing, corrupt, truncated, of the wrong
                shape or checksum, or its time column is not finite and strictly increasing.
                The message names the file and the problem.
        """
        info = self.info(episode_id)
        episode_id = info.episode_id
        folder = self.episode_dir(episode_id)
        if info.status not in LOADABLE:
            why = f" ({info.reason})" if info.reason else ""
            raise DatasetError(
                f"{folder / META_FILE}: episode {episode_id} is {info.status}{why}; "
                f"only {' and '.join(LOADABLE)} episodes have data to load"
            )
        return Episode(info, read_signals(folder, info))
    def check(self) -> list[Problem]:
        """Every inconsistency, without modifying anything (one Problem per file and fault).

        Checks ``dataset.json``; every entry of ``episodes/``; every ``meta.json``; every
        loadable episode's ``signals.npz`` (size, SHA-256, columns, shapes, timestamps);
        episodes left ``recording`` by a dead recorder; and that ``index.json`` matches the
        folders. Live recordings, ``incomplete`` episodes and writers' temporary files (names
        starting with a dot) are not problems.
        """
        return check_dataset(self.root)

    # -- writing ------------------------------------------------------------------------------

    def begin_episode(
        self,
        meta: EpisodeMeta,
        columns: tuple[str, ...],
        units: tuple[str, ...] | None = None,
        *,
        time_column: str = "time_s",
        flush_interval_s: float = DEFAULT_FLUSH_INTERVAL_S,
        n_buffers: int = DEFAULT_N_BUFFERS,
        episode_id: str | None = None,
    ) -> EpisodeRecorder:
        """Start recording an episode; its folder exists (status ``recording``) on return.

        Args:
            meta: participant, modality, trial, link profile, seed, config, version, period.
            columns: column names in row order, units in the names (e.g. ``SLAVE_COLUMNS``);
                must include ``time_column``.
            units: unit per column; None derives them from the names (:func:`unit_of`).
            time_column: the sim-time column [s]; rows must have it finite and increasing.
            flush_interval_s: sim time per chunk handed to the disk writer [s]; a kill loses
                fewer than ``n_buffers * flush_interval_s`` seconds (0.75 s by default).
            n_buffers: chunk buffers (>= 2).
            episode_id: the id to record under (six or more digits, not yet in the dataset); None
                takes the next free one. Processes recording into one dataset at once use it
                to number their episodes in a planned order rather than in the order they start.

        Returns:
            The recorder (a context manager).

        Raises:
            DatasetError: invalid columns or flush settings, an ``episode_id`` that is malformed
                or taken, or the folder cannot be written.
        """
        unit_tuple = validate_columns(tuple(columns), units, time_column)
        if not (math.isfinite(flush_interval_s) and flush_interval_s > 0) or n_buffers < 2:
            raise DatasetError(
                f"flush_interval_s = {flush_interval_s!r} (expected > 0), "
                f"n_buffers = {n_buffers!r} (expected >= 2)"
            )
        chunk_rows = max(1, math.floor(flush_interval_s / meta.control_period_s + 1e-6))
        try:
            with self._lock(exclusive=True):
                eid = self._next_id() if episode_id is None else self._free_id(episode_id)
                staging = self.episodes_dir / f".{eid}{STAGING_SUFFIX}"
                staging.mkdir()
                fd = os.open(staging / RAW_FILE, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_APPEND,
                             0o644)
                try:
                    if not try_lock_exclusive(fd):  # pragma: no cover - a fresh file
                        raise DatasetError(f"{staging / RAW_FILE}: locked by another process")
                    info = EpisodeInfo(
                        episode_id=eid,
                        status="recording",
                        meta=meta,
                        columns=tuple(columns),
                        units=unit_tuple,
                        time_column=time_column,
                        rows=0,
                        start_wall_time_s=time.time(),
                    )
                    atomic_write_json(staging / META_FILE, info_to_json(info))
                    folder = self.episode_dir(eid)
                    os.rename(staging, folder)
                    fsync_dir(self.episodes_dir)
                    self._update_index(info)
                except BaseException:
                    os.close(fd)
                    shutil.rmtree(staging, ignore_errors=True)
                    raise
        except OSError as exc:
            raise DatasetError(f"{self.episodes_dir}: cannot begin an episode: {exc}") from exc
        log.info("episode %s: recording %d columns in %s", eid, len(columns), folder)
        return EpisodeRecorder(folder, info, fd, self._commit, chunk_rows, n_buffers)

    def next_episode_id(self) -> str:
        """The id :meth:`begin_episode` would give an episode begun now."""
        with self._lock(exclusive=False):
            return self._next_id()

    def _free_id(self, eid: str) -> str:
        if type(eid) is not str or not is_episode_id(eid):
            raise DatasetError(
                f"episode_id = {eid!r}: expected six or more decimal digits, e.g. '000001'"
            )
        for taken in (self.episode_dir(eid), self.episodes_dir / f".{eid}{STAGING_SUFFIX}"):
            if taken.exists():
                raise DatasetError(f"episode_id = {eid!r}: {taken} exists already")
        return eid

    def _next_id(self) -> str:
        numbers = [0]
        for p in self.episodes_dir.iterdir():
            name = p.name.removeprefix(".").removesuffix(STAGING_SUFFIX)
            if is_episode_id(name):
                numbers.append(int(name))
        return f"{max(numbers) + 1:06d}"

    def _commit(self, info: EpisodeInfo) -> None:
        """Write an episode's ``meta.json``, then its index entry (under the dataset lock)."""
        with self._lock(exclusive=True):
            atomic_write_json(self.episode_dir(info.episode_id) / META_FILE, info_to_json(info))
            self._update_index(info)

    def _update_index(self, info: EpisodeInfo) -> None:
        """Replace (or add) one episode's entry in ``index.json`` (dataset lock held).

        One file read and written whatever the dataset's size; an unreadable index is rebuilt
        from the folders instead.
        """
        try:
            entries = read_index(self.root / INDEX_FILE)
        except DatasetError as exc:
            log.warning("%s; rebuilding it from the episode folders", exc)
            self._write_index()
            return
        entries = [e for e in entries if e["episode_id"] != info.episode_id]
        entries.append(index_entry(info))
        entries.sort(key=lambda e: (len(e["episode_id"]), e["episode_id"]))
        atomic_write_json(self.root / INDEX_FILE, index_json(entries))
    def _write_index(self) -> list[dict[str, Any]]:
        return write_index(self.root)

    def rebuild_index(self) -> None:
        """Rewrite ``index.json`` from the episode folders.

        Raises:
            DatasetError: the index cannot be written.
        """
        try:
            with self._lock(exclusive=True):
                self._write_index()
        except OSError as exc:
            raise DatasetError(f"{self.root / INDEX_FILE}: cannot write: {exc}") from exc
