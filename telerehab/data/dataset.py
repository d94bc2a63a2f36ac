"""Dataset: a folder of episodes with an index, crash-safe recording, recovery and checks.

Design (the format itself is described in :mod:`telerehab.data`):

* **The episode folders are the truth, ``index.json`` is derived.** Two files cannot be
  replaced atomically together, so every state change writes the episode's ``meta.json`` first
  (tmp + fsync + rename + directory fsync) and then rewrites ``index.json`` the same way, from
  the folders. A kill between the two leaves an index one change behind, which
  :meth:`Dataset.open` reconciles and :meth:`Dataset.check` reports; it can never leave a torn
  file or an index entry without its folder.
* **An episode appears atomically.** It is assembled in ``episodes/.<id>.staging/`` (empty
  ``signals.f64`` + ``meta.json`` with status ``recording``) and renamed into place, so an
  ``episodes/<id>/`` folder always has a ``meta.json``.
* **Liveness by ``flock``.** The recorder holds an exclusive ``flock`` on its ``signals.f64``
  for the whole episode. The kernel drops it when the process dies, even by SIGKILL, so
  recovery can tell a dead recorder from a live one (another process, or this one, may open
  the dataset while a recording runs) without PID files or timeouts. Structural changes (new
  episode id, meta + index writes, recovery) hold ``dataset.lock`` exclusively for a few
  milliseconds; recorders of different episodes may run concurrently.
* **Raw rows while recording, one ``.npz`` when done.** Appending fixed-size chunks of
  float64 rows to a header-less file is the cheapest durable write and can be cut anywhere:
  recovery keeps the whole rows whose time column is finite and strictly increasing. The
  finished episode is a single ``signals.npz`` (one array per column) whose size and SHA-256
  are in ``meta.json``, so truncation and bit flips are detected on every load.
* **The control loop never waits for the disk.** Chunks are written and fsync'd by a writer
  thread (see :mod:`telerehab.data.recorder`); fsync takes 0.1–20 ms depending on the disk,
  longer than a 1 kHz tick.
* **Recovery never touches a finished episode's data.** It converts a dead ``recording``
  episode to ``recovered`` (or ``incomplete`` if no row survived), removes temporary files and
  staging folders of dead writers, deletes a ``signals.f64`` left beside a finished
  ``signals.npz``, and rewrites a stale index.

POSIX only (``fcntl.flock``); use a local filesystem (``flock`` over NFS is unreliable).
"""

from __future__ import annotations

import json
import logging
import math
import os
import shutil
import time
from collections.abc import Iterator
from contextlib import AbstractContextManager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

from telerehab import __version__
from telerehab.data._fs import (
    atomic_write_json,
    folder_lock,
    fsync_dir,
    remove_tmp_files,
    try_lock_exclusive,
)
from telerehab.data.episode import (
    DATA_FILE,
    META_FILE,
    RAW_FILE,
    Episode,
    read_raw,
    read_signals,
    valid_prefix,
    write_signals,
)
from telerehab.data.meta import (
    LOADABLE,
    EpisodeInfo,
    EpisodeMeta,
    info_from_json,
    info_to_json,
    is_episode_id,
    validate_columns,
)
from telerehab.data.recorder import DEFAULT_FLUSH_INTERVAL_S, DEFAULT_N_BUFFERS, EpisodeRecorder
from telerehab.errors import DatasetError

log = logging.getLogger(__name__)

DATASET_FILE: Final = "dataset.json"
INDEX_FILE: Final = "index.json"
LOCK_FILE: Final = "dataset.lock"
EPISODES_DIR: Final = "episodes"
STAGING_SUFFIX: Final = ".staging"
DATASET_FORMAT: Final = "telerehab.dataset"
INDEX_FORMAT: Final = "telerehab.dataset.index"
FORMAT_VERSION: Final = 1
INDEX_FIELDS: Final = (
    "episode_id",
    "status",
    "participant",
    "modality",
    "trial",
    "rows",
    "duration_s",
    "start_wall_time_s",
    "sha256",
)


@dataclass(frozen=True)
class Problem:
    """One inconsistency found by :meth:`Dataset.check`.

    Attributes:
        path: the file (or folder) at fault.
        message: what is wrong with it.
    """

    path: Path
    message: str

    def __str__(self) -> str:
        return f"{self.path}: {self.message}"


def _problem(exc: DatasetError, *paths: Path) -> Problem:
    """A Problem from an error whose message starts with one of ``paths``."""
    text = str(exc)
    for p in paths:
        if text.startswith(f"{p}: "):
            return Problem(p, text[len(str(p)) + 2 :])
    return Problem(paths[0], text)


def index_entry(info: EpisodeInfo) -> dict[str, Any]:
    """The summary of one episode that ``index.json`` lists (keys :data:`INDEX_FIELDS`)."""
    return {
        "episode_id": info.episode_id,
        "status": info.status,
        "participant": info.meta.participant,
        "modality": info.meta.modality,
        "trial": info.meta.trial,
        "rows": info.rows,
        "duration_s": info.duration_s,
        "start_wall_time_s": info.start_wall_time_s,
        "sha256": info.sha256,
    }


def _read_json(path: Path) -> Any:
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise DatasetError(f"{path}: missing") from None
    except (OSError, UnicodeError) as exc:
        raise DatasetError(f"{path}: cannot read: {exc}") from exc
    try:
        return json.loads(text)
    except ValueError as exc:
        raise DatasetError(f"{path}: not valid JSON ({exc})") from exc


def read_info(folder: Path) -> EpisodeInfo:
    """Read and validate ``<folder>/meta.json``.

    Raises:
        DatasetError: missing, not JSON, invalid, or naming another episode than its folder.
    """
    path = folder / META_FILE
    info = info_from_json(_read_json(path), path)
    if info.episode_id != folder.name:
        raise DatasetError(
            f"{path}: episode_id {info.episode_id!r} does not match its folder {folder.name!r}"
        )
    return info


def _is_live(folder: Path) -> bool:
    """Whether a recorder holds the ``flock`` on ``<folder>/signals.f64``."""
    try:
        fd = os.open(folder / RAW_FILE, os.O_RDONLY)
    except FileNotFoundError:
        return False
    try:
        return not try_lock_exclusive(fd)
    finally:
        os.close(fd)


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
            atomic_write_json(root / INDEX_FILE, _index_json([]))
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
        _check_dataset_json(root / DATASET_FILE)
        if not (root / EPISODES_DIR).is_dir():
            raise DatasetError(f"{root / EPISODES_DIR}: missing (every dataset has this folder)")
        dataset = cls(root)
        if recover:
            try:
                with dataset._lock(exclusive=True):
                    dataset.repairs = tuple(dataset._recover())
            except OSError as exc:
                raise DatasetError(f"{root}: cannot recover: {exc}") from exc
            for line in dataset.repairs:
                log.warning("%s: %s", root, line)
        return dataset

    # -- reading ------------------------------------------------------------------------------

    def _episode_folders(self) -> list[Path]:
        folders = [p for p in self.episodes_dir.iterdir() if is_episode_id(p.name) and p.is_dir()]
        return sorted(folders, key=lambda p: int(p.name))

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
        problems: list[Problem] = []
        try:
            _check_dataset_json(self.root / DATASET_FILE)
        except DatasetError as exc:
            problems.append(_problem(exc, self.root / DATASET_FILE))
        if not self.episodes_dir.is_dir():
            return [*problems, Problem(self.episodes_dir, "missing")]
        with self._lock(exclusive=False):
            for entry in sorted(self.episodes_dir.iterdir()):
                if entry.name.startswith("."):
                    continue  # a writer's temporary file or staging folder (open() cleans up)
                if not (is_episode_id(entry.name) and entry.is_dir()):
                    problems.append(Problem(entry, "unexpected entry (not an episode folder)"))
            derived: list[dict[str, Any]] = []
            for folder in self._episode_folders():
                try:
                    info = read_info(folder)
                except DatasetError as exc:
                    problems.append(_problem(exc, folder / META_FILE))
                    continue
                derived.append(index_entry(info))
                if info.status == "recording" and not _is_live(folder):
                    problems.append(
                        Problem(folder / META_FILE, "left 'recording' by a recorder that is no "
                                "longer running (open the dataset to recover it)")
                    )
                elif info.status in LOADABLE:
                    try:
                        read_signals(folder, info)
                    except DatasetError as exc:
                        problems.append(_problem(exc, folder / DATA_FILE, folder / META_FILE))
            problems.extend(self._index_problems(derived))
        return problems

    def _index_problems(self, derived: list[dict[str, Any]]) -> list[Problem]:
        path = self.root / INDEX_FILE
        try:
            stored = _read_index(path)
        except DatasetError as exc:
            return [_problem(exc, path)]
        problems = []
        by_id = {e["episode_id"]: e for e in stored}
        for entry in derived:
            eid = entry["episode_id"]
            old = by_id.pop(eid, None)
            if old is None:
                problems.append(Problem(path, f"episode {eid} is missing from the index"))
                continue
            for key in INDEX_FIELDS:
                if old.get(key) != entry[key]:
                    problems.append(
                        Problem(path, f"episode {eid}: {key} is {old.get(key)!r}, "
                                f"its meta.json says {entry[key]!r}")
                    )
        for eid in by_id:
            problems.append(
                Problem(path, f"lists episode {eid}, which has no valid episodes/{eid}/meta.json")
            )
        return problems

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
            entries = _read_index(self.root / INDEX_FILE)
        except DatasetError as exc:
            log.warning("%s; rebuilding it from the episode folders", exc)
            self._write_index()
            return
        entries = [e for e in entries if e["episode_id"] != info.episode_id]
        entries.append(index_entry(info))
        entries.sort(key=lambda e: (len(e["episode_id"]), e["episode_id"]))
        atomic_write_json(self.root / INDEX_FILE, _index_json(entries))

    def _derived_index(self) -> list[dict[str, Any]]:
        entries = []
        for folder in self._episode_folders():
            try:
                entries.append(index_entry(read_info(folder)))
            except DatasetError as exc:  # reported by check(); the index lists valid episodes
                log.warning("index leaves out %s: %s", folder.name, exc)
        return entries

    def _write_index(self) -> list[dict[str, Any]]:
        entries = self._derived_index()
        atomic_write_json(self.root / INDEX_FILE, _index_json(entries))
        return entries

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

    # -- recovery -----------------------------------------------------------------------------

    def _recover(self) -> Iterator[str]:
        """Repair what dead writers left; yield one sentence per repair (dataset lock held)."""
        try:
            stale = _read_index(self.root / INDEX_FILE) != self._derived_index()
            why = "it was behind the episode folders"
        except DatasetError as exc:
            stale, why = True, str(exc)
        changed = False
        for p in remove_tmp_files(self.root):
            yield f"removed temporary file {p.name}"
        for entry in self.episodes_dir.iterdir():
            if entry.name.endswith(STAGING_SUFFIX) and entry.is_dir():
                shutil.rmtree(entry)
                yield f"removed {entry.name} (a recorder was killed while starting an episode)"
        for folder in self._episode_folders():
            try:
                info = read_info(folder)
            except DatasetError:
                continue  # never guess: check() reports it
            if info.status == "recording":
                line = self._recover_episode(folder, info)
                if line:
                    changed = True
                    yield line
            elif info.status in LOADABLE and (folder / RAW_FILE).exists() and not _is_live(folder):
                (folder / RAW_FILE).unlink(missing_ok=True)  # finished; the npz is the record
                fsync_dir(folder)
                yield f"episode {info.episode_id}: removed the leftover {RAW_FILE}"
        if stale or changed:
            self._write_index()
        if stale:
            yield f"rewrote {INDEX_FILE} ({why})"

    def _recover_episode(self, folder: Path, info: EpisodeInfo) -> str | None:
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


def _index_json(entries: list[dict[str, Any]]) -> dict[str, Any]:
    return {"format": INDEX_FORMAT, "format_version": FORMAT_VERSION, "episodes": entries}


def _read_index(path: Path) -> list[dict[str, Any]]:
    """The entries of ``index.json``.

    Raises:
        DatasetError: missing, not JSON, wrong format or version, malformed entries.
    """
    obj = _read_json(path)
    if not isinstance(obj, dict) or obj.get("format") != INDEX_FORMAT:
        raise DatasetError(f"{path}: not a {INDEX_FORMAT} file (field 'format')")
    if obj.get("format_version") != FORMAT_VERSION:
        raise DatasetError(
            f"{path}: format_version {obj.get('format_version')!r} is not supported "
            f"(supported: {FORMAT_VERSION})"
        )
    entries = obj.get("episodes")
    if not isinstance(entries, list) or not all(
        isinstance(e, dict) and isinstance(e.get("episode_id"), str) for e in entries
    ):
        raise DatasetError(f"{path}: field 'episodes' must be a list of objects with episode_id")
    result: list[dict[str, Any]] = entries
    return result


def _check_dataset_json(path: Path) -> None:
    if not path.exists():
        raise DatasetError(f"{path}: missing, so {path.parent} is not a telerehab dataset")
    obj = _read_json(path)
    if not isinstance(obj, dict) or obj.get("format") != DATASET_FORMAT:
        raise DatasetError(f"{path}: not a {DATASET_FORMAT} file (field 'format')")
    if obj.get("format_version") != FORMAT_VERSION:
        raise DatasetError(
            f"{path}: format_version {obj.get('format_version')!r} is not supported "
            f"(supported: {FORMAT_VERSION})"
        )
