"""EpisodeRecorder: rows into a preallocated buffer, chunks streamed to disk off the control thread.

Made by :meth:`telerehab.data.Dataset.begin_episode`. ``append_row`` is one row write into a
preallocated numpy buffer; every ``chunk_rows`` rows the full buffer is handed to a writer
thread that ``write``s it to ``signals.f64`` and ``fsync``s, while the control thread fills the
next of ``n_buffers`` buffers. The control thread only waits for the disk if every buffer is
still queued (counted in :attr:`RecorderStats.stalls`), which bounds what a kill can lose to
``n_buffers * chunk_rows`` rows.
"""

from __future__ import annotations

import logging
import os
import queue
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Final, Literal

import numpy as np
from numpy.typing import NDArray

from telerehab.data.episode import RAW_DTYPE, RAW_FILE, read_raw, time_problem, write_signals
from telerehab.data.meta import EpisodeInfo
from telerehab.errors import DatasetError

log = logging.getLogger(__name__)

DEFAULT_FLUSH_INTERVAL_S: Final = 0.25
"""Sim time per chunk [s]: with three buffers a kill loses < 0.75 s of rows."""
DEFAULT_N_BUFFERS: Final = 3

Commit = Callable[[EpisodeInfo], None]
"""Writes an episode's new ``meta.json`` and the dataset index (the dataset's job)."""


@dataclass(frozen=True, slots=True)
class RecorderStats:
    """What a recorder did so far.

    Attributes:
        rows: rows appended.
        chunk_rows: rows per chunk handed to the writer.
        chunks_written: chunks written and fsync'd.
        stalls: hand-offs that had to wait for the writer (disk slower than the loop).
        flush_s: duration of each chunk's write + fsync in the writer thread [s].
    """

    rows: int
    chunk_rows: int
    chunks_written: int
    stalls: int
    flush_s: tuple[float, ...]


class _ChunkWriter:
    """A thread that writes handed-over buffers to the raw file, then fsyncs it."""

    def __init__(self, fd: int, buffers: list[NDArray[np.float64]], name: str) -> None:
        self._fd = fd
        self._buffers = buffers
        self._todo: queue.SimpleQueue[tuple[int, int] | threading.Event | None] = (
            queue.SimpleQueue()
        )
        self._free: queue.SimpleQueue[int] = queue.SimpleQueue()
        for i in range(1, len(buffers)):
            self._free.put(i)
        self.error: OSError | None = None
        self.flush_s: list[float] = []
        self.rows_written = 0
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def submit(self, index: int, rows: int) -> None:
        """Queue ``rows`` rows of buffer ``index`` for writing."""
        self._todo.put((index, rows))

    def sync(self) -> None:
        """Wait until every chunk queued so far is written and fsync'd."""
        done = threading.Event()
        self._todo.put(done)
        done.wait()

    def take_free(self) -> tuple[int, bool]:
        """A free buffer's index, and whether we had to wait for it."""
        try:
            return self._free.get_nowait(), False
        except queue.Empty:
            return self._free.get(), True

    def close(self) -> None:
        """Write what is queued and stop the thread."""
        if self._thread.is_alive():
            self._todo.put(None)
            self._thread.join()

    def _run(self) -> None:
        while (item := self._todo.get()) is not None:
            if isinstance(item, threading.Event):
                item.set()
                continue
            index, rows = item
            if self.error is None:
                t0 = time.perf_counter()
                try:
                    view = memoryview(self._buffers[index][:rows].data).cast("B")
                    while view:
                        view = view[os.write(self._fd, view) :]
                    os.fsync(self._fd)
                    self.rows_written += rows
                except OSError as exc:
                    self.error = exc
                self.flush_s.append(time.perf_counter() - t0)
            self._free.put(index)


class EpisodeRecorder:
    """Records one episode, row by row; finish it, or use it as a context manager.

    ``with dataset.begin_episode(meta, columns) as rec:`` finishes the episode when the block
    ends normally and marks it ``incomplete`` (keeping ``signals.f64``) if it raises.

    ``append_row`` is meant for the control loop (a few µs); ``finish`` and ``abort`` do
    blocking I/O (milliseconds: reading back the raw file, writing ``signals.npz``, fsyncs) and
    belong between trials.

    Args:
        folder: the episode folder (``episodes/<id>``).
        info: the episode's ``meta.json`` as written at the start (status ``recording``).
        raw_fd: ``signals.f64`` opened for appending, with an exclusive ``flock`` held.
        commit: writes a new ``meta.json`` and the index.
        chunk_rows: rows per chunk handed to the writer thread (>= 1).
        n_buffers: chunk buffers (>= 2); a kill loses fewer than ``n_buffers * chunk_rows`` rows.
    """

    def __init__(
        self,
        folder: Path,
        info: EpisodeInfo,
        raw_fd: int,
        commit: Commit,
        chunk_rows: int,
        n_buffers: int = DEFAULT_N_BUFFERS,
    ) -> None:
        if chunk_rows < 1 or n_buffers < 2:
            raise DatasetError(
                f"EpisodeRecorder: chunk_rows = {chunk_rows} (>= 1), n_buffers = {n_buffers} (>= 2)"
            )
        self.folder = folder
        self.info = info
        self._fd = raw_fd
        self._commit = commit
        self._n_columns = len(info.columns)
        self._chunk_rows = chunk_rows
        self._buffers: list[NDArray[np.float64]] = [
            np.zeros((chunk_rows, self._n_columns), dtype=RAW_DTYPE) for _ in range(n_buffers)
        ]
        self._current = 0
        self._buf = self._buffers[0]
        self._n = 0
        self._rows = 0
        self._stalls = 0
        self._state: Literal["recording", "finished", "aborted"] = "recording"
        self._writer = _ChunkWriter(raw_fd, self._buffers, f"recorder-{info.episode_id}")

    @property
    def episode_id(self) -> str:
        """The episode's id (its folder name)."""
        return self.info.episode_id

    @property
    def raw_path(self) -> Path:
        """The raw file being appended to."""
        return self.folder / RAW_FILE

    def append_row(self, values: Sequence[float]) -> None:
        """Record one tick: ``values`` in column order (what was applied, after safety).

        Raises:
            DatasetError: wrong number of values, the recorder is closed, or the writer thread
                failed to write an earlier chunk (disk full, I/O error).
        """
        if len(values) != self._n_columns or self._state != "recording":
            raise self._append_error(len(values))
        self._buf[self._n] = values
        self._n += 1
        self._rows += 1
        if self._n == self._chunk_rows:
            self._hand_off()

    def _append_error(self, n_values: int) -> DatasetError:
        if self._state != "recording":
            return DatasetError(f"episode {self.episode_id}: append_row after {self._state}")
        return DatasetError(
            f"episode {self.episode_id}: append_row got {n_values} values, "
            f"expected {self._n_columns} ({', '.join(self.info.columns)})"
        )

    def _hand_off(self) -> None:
        writer = self._writer
        writer.submit(self._current, self._n)
        self._current, stalled = writer.take_free()
        self._stalls += stalled
        self._buf = self._buffers[self._current]
        self._n = 0
        if writer.error is not None:
            raise DatasetError(f"{self.raw_path}: cannot write: {writer.error}")

    def flush(self) -> None:
        """Put every row appended so far on disk (written and fsync'd), waiting for it.

        Blocks for a disk flush (milliseconds): for trial boundaries, not for the control loop,
        which the periodic chunk hand-off already covers.

        Raises:
            DatasetError: the recorder is closed or the writer failed.
        """
        if self._state != "recording":
            raise DatasetError(f"episode {self.episode_id}: flush after {self._state}")
        if self._n:
            self._hand_off()
        self._writer.sync()
        if self._writer.error is not None:
            raise DatasetError(f"{self.raw_path}: cannot write: {self._writer.error}")

    def stats(self) -> RecorderStats:
        """Rows, chunks, stalls and flush durations so far."""
        return RecorderStats(
            rows=self._rows,
            chunk_rows=self._chunk_rows,
            chunks_written=len(self._writer.flush_s),
            stalls=self._stalls,
            flush_s=tuple(self._writer.flush_s),
        )

    def _drain(self) -> None:
        """Write the partial chunk and stop the writer."""
        if self._n:
            self._writer.submit(self._current, self._n)
            self._n = 0
        self._writer.close()

    def finish(self) -> EpisodeInfo:
        """Write ``signals.npz`` and mark the episode ``complete``.

        An episode without rows is marked ``incomplete`` instead (and returned).

        Returns:
            The final ``meta.json``.

        Raises:
            DatasetError: already finished or aborted; the raw file cannot be written or read
                back; the time column is not finite and strictly increasing (the episode is
                then marked ``incomplete``).
        """
        if self._state != "recording":
            raise DatasetError(f"episode {self.episode_id}: finish after {self._state}")
        self._drain()
        if self._writer.error is not None:
            self._abort(f"cannot write {RAW_FILE}: {self._writer.error}")
            raise DatasetError(f"{self.raw_path}: cannot write: {self._writer.error}")
        if self._rows == 0:
            log.warning("episode %s finished without rows: marked incomplete", self.episode_id)
            return self._abort("finished without rows")
        try:
            table, size = read_raw(self.raw_path, self._n_columns)
        except OSError as exc:
            self._abort(f"cannot read back {RAW_FILE}: {exc}")
            raise DatasetError(f"{self.raw_path}: cannot read back: {exc}") from exc
        if table.shape[0] != self._rows or size != self._rows * self._n_columns * 8:
            reason = f"{RAW_FILE} holds {size} bytes, expected {self._rows} rows"
            self._abort(reason)
            raise DatasetError(f"{self.raw_path}: {reason}")
        bad = time_problem(table[:, self.info.columns.index(self.info.time_column)])
        if bad is not None:
            reason = f"time column {self.info.time_column!r} {bad[1]}"
            self._abort(reason)
            raise DatasetError(f"episode {self.episode_id}: {reason}; marked incomplete")
        try:
            info = write_signals(self.folder, self.info, table)
            info = info.replace(status="complete", end_wall_time_s=time.time())
            self._commit(info)
        except OSError as exc:
            self._abort(f"cannot write signals.npz: {exc}")
            raise DatasetError(f"{self.folder}: cannot write signals.npz: {exc}") from exc
        self.info = info
        self._state = "finished"
        self.raw_path.unlink(missing_ok=True)  # redundant now; the npz is the record
        os.close(self._fd)  # releases the flock: the episode is no longer live
        return info

    def abort(self, reason: str) -> EpisodeInfo:
        """Mark the episode ``incomplete`` with ``reason``, keeping ``signals.f64`` as is.

        Raises:
            DatasetError: already finished or aborted.
        """
        if self._state != "recording":
            raise DatasetError(f"episode {self.episode_id}: abort after {self._state}")
        self._drain()
        return self._abort(reason)

    def _abort(self, reason: str) -> EpisodeInfo:
        self._state = "aborted"
        info = self.info.replace(
            status="incomplete",
            rows=self._writer.rows_written,
            reason=reason,
            end_wall_time_s=time.time(),
            data_bytes=None,
            sha256=None,
        )
        try:
            self._commit(info)
        finally:
            os.close(self._fd)
        self.info = info
        return info

    def __enter__(self) -> EpisodeRecorder:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self._state != "recording":
            return
        if exc_type is None:
            self.finish()
            return
        try:
            self.abort(f"recording raised {exc_type.__name__}: {exc}")
        except (OSError, DatasetError) as abort_exc:  # keep the original exception visible
            log.error("episode %s: cannot mark incomplete: %s", self.episode_id, abort_exc)
