"""SessionRecorder: the slave process records each master's demonstration as a dataset episode."""

from __future__ import annotations

import dataclasses
import logging
import math
import queue
import threading
from dataclasses import dataclass, field
from typing import Final, Literal

from telerehab.config.dump import config_json
from telerehab.config.slave import SlaveConfig
from telerehab.data import Dataset, EpisodeInfo, EpisodeMeta
from telerehab.data.recorder import EpisodeRecorder
from telerehab.errors import DatasetError
from telerehab.robot.columns import SLAVE_COLUMNS
from telerehab.robot.side import SlaveSide

_LOG = logging.getLogger(__name__)

RECORD_COLUMNS: Final = (*SLAVE_COLUMNS, "patient_force_n")
"""An episode recorded by the slave: its signal table's row (what was applied, after safety)
and the simulated patient's spring force."""
DEFAULT_IDLE_END_S: Final = 2.0
"""A master silent this long (the slave holding) ends its episode [s]."""
DEFAULT_MAX_PENDING_ROWS: Final = 10_000
"""Rows kept in memory while the worker opens an episode's files; more are dropped (counted)."""
_AGE_INDEX: Final = SLAVE_COLUMNS.index("cmd_age_s")


@dataclass(eq=False)
class _Episode:
    """One episode as the loop thread and the worker thread hand it to each other.

    The loop thread owns it (appends rows) until it queues the ``finish`` job; after that only
    the worker touches it. ``recorder`` is set once, by the worker, after ``begin``.
    """

    meta: EpisodeMeta
    epoch: int
    pending: list[tuple[float, ...]] = field(default_factory=list)
    recorder: EpisodeRecorder | None = None
    failed: str = ""
    dropped_rows: int = 0


_Job = tuple[Literal["begin", "finish"], _Episode]


class SessionRecorder:
    """Records the slave's session into a dataset: one episode per master stream (epoch).

    An episode begins at the tick the slave engages a master's stream and takes every tick from
    then on (holds included), until a new stream (a restarted or another master) is engaged,
    the master has been silent for ``idle_end_s`` (it finished or died), or :meth:`close`.
    Rows go through the crash-safe :class:`~telerehab.data.recorder.EpisodeRecorder`; opening
    and finishing an episode's files (fsyncs, milliseconds) happen on a worker thread, so the
    control loop never waits for the disk: the rows of the few ticks before the files are open
    wait in memory. A killed slave leaves its episode ``recording`` on disk; the next
    :meth:`Dataset.open` (a restarted ``telerehab slave --record``) recovers it.

    Recording errors (disk full, ...) are logged and end that episode; they never stop the
    control loop.

    Args:
        dataset: where to record (opened or created by the caller).
        cfg: the slave's config (metadata: seed, period, link, config).
        participant: the participant number written in the episodes' metadata.
        idle_end_s: a master silent this long ends its episode [s].
        max_pending_rows: rows kept in memory while an episode's files are being opened.
    """

    def __init__(
        self,
        dataset: Dataset,
        cfg: SlaveConfig,
        *,
        participant: int = 0,
        idle_end_s: float = DEFAULT_IDLE_END_S,
        max_pending_rows: int = DEFAULT_MAX_PENDING_ROWS,
    ) -> None:
        if not (math.isfinite(idle_end_s) and idle_end_s > cfg.safety.watchdog_timeout_s):
            raise DatasetError(
                f"SessionRecorder: idle_end_s = {idle_end_s!r}; allowed: > the watchdog "
                f"timeout {cfg.safety.watchdog_timeout_s} s"
            )
        self.dataset = dataset
        self.idle_end_s = idle_end_s
        self.participant = participant
        self._cfg = cfg
        self._config_json = {"slave": config_json(dataclasses.asdict(cfg))}
        self._max_pending = max_pending_rows
        trials = [
            info.meta.trial
            for info in dataset.episodes()
            if info.meta.participant == participant and info.meta.modality == "tmkt"
        ]
        self._next_trial = max(trials) + 1 if trials else 0
        self._current: _Episode | None = None
        self._jobs: queue.SimpleQueue[_Job | None] = queue.SimpleQueue()
        self.finished: list[EpisodeInfo] = []
        """Episodes finished so far (appended by the worker thread)."""
        self.errors: list[str] = []
        """Recording errors so far, one line each."""
        self._worker = threading.Thread(target=self._run, name="session-recorder", daemon=True)
        self._worker.start()

    @property
    def recording(self) -> bool:
        """Whether an episode is being recorded now."""
        return self._current is not None

    def record(
        self, row: tuple[float, ...], *, engaged: bool, epoch: int | None, command_age_s: float
    ) -> None:
        """Take one tick (on the control thread; a row write, no I/O).

        Args:
            row: the tick's values in :data:`RECORD_COLUMNS` order.
            engaged: whether the slave follows a master at this tick.
            epoch: the stream epoch of the newest accepted command (None: none yet).
            command_age_s: time since the newest command was accepted [s] (NaN: none yet).
        """
        current = self._current
        if current is not None:
            if engaged and epoch != current.epoch:
                self._end()  # another master took over: its own episode (below)
            else:
                self._append(current, row)
                if not engaged and command_age_s >= self.idle_end_s:
                    self._end()
                return
        if engaged and epoch is not None:
            self._append(self._begin(epoch), row)

    def record_side(self, side: SlaveSide) -> None:
        """Take the tick ``side`` just ran: its applied row, the patient's force, its state."""
        row = side.last_row
        latest = side.inbox.latest
        self.record(
            (*row, side.station.sim.patient_force_n),
            engaged=side.engaged,
            epoch=None if latest is None else latest.epoch,
            command_age_s=row[_AGE_INDEX],
        )

    def close(self) -> list[EpisodeInfo]:
        """Finish the episode in progress and stop the worker (blocking: at the end of a run).

        Returns:
            Every episode finished by this recorder.
        """
        if self._current is not None:
            self._end()
        if self._worker.is_alive():
            self._jobs.put(None)
            self._worker.join()
        return list(self.finished)

    def _begin(self, epoch: int) -> _Episode:
        cfg = self._cfg
        meta = EpisodeMeta(
            participant=self.participant,
            modality="tmkt",
            trial=self._next_trial,
            control_period_s=cfg.sim.timestep_s,
            seed=cfg.seed,
            link_profile={
                "feedback": config_json(dataclasses.asdict(cfg.link.impairment)),
                "command": "set on the master (not known to the slave)",
                "command_epoch": epoch,
            },
            config=self._config_json,
        )
        self._next_trial += 1
        episode = _Episode(meta, epoch)
        self._current = episode
        self._jobs.put(("begin", episode))
        return episode

    def _end(self) -> None:
        episode = self._current
        self._current = None
        if episode is not None:
            self._jobs.put(("finish", episode))

    def _append(self, episode: _Episode, row: tuple[float, ...]) -> None:
        if episode.failed:
            return
        recorder = episode.recorder
        if recorder is None:
            if len(episode.pending) < self._max_pending:
                episode.pending.append(row)
            else:
                episode.dropped_rows += 1
            return
        try:
            if episode.pending:
                for pending in episode.pending:
                    recorder.append_row(pending)
                episode.pending.clear()
            recorder.append_row(row)
        except DatasetError as exc:
            episode.failed = str(exc)
            self.errors.append(str(exc))
            _LOG.error("recording stopped: %s", exc)

    def _run(self) -> None:
        """The worker: open and finish episodes, in the order the loop asked."""
        while (job := self._jobs.get()) is not None:
            kind, episode = job
            try:
                if kind == "begin":
                    episode.recorder = self.dataset.begin_episode(episode.meta, RECORD_COLUMNS)
                    _LOG.info(
                        "recording episode %s (participant %d, trial %d, command stream %d)",
                        episode.recorder.episode_id,
                        episode.meta.participant,
                        episode.meta.trial,
                        episode.epoch,
                    )
                else:
                    self._finish(episode)
            except DatasetError as exc:
                episode.failed = episode.failed or str(exc)
                self.errors.append(str(exc))
                _LOG.error("recording failed: %s", exc)

    def _finish(self, episode: _Episode) -> None:
        recorder = episode.recorder
        if recorder is None:
            return  # its begin failed (logged then)
        if episode.failed:
            recorder.abort(episode.failed)
            return
        for pending in episode.pending:
            recorder.append_row(pending)
        episode.pending.clear()
        info = recorder.finish()
        self.finished.append(info)
        dropped = episode.dropped_rows
        lost = f", {dropped} rows dropped while opening" if dropped else ""
        _LOG.info(
            "episode %s %s: %d rows, %.2f s%s",
            info.episode_id,
            info.status,
            info.rows,
            info.duration_s,
            lost,
        )


class RecordingSlave:
    """A :class:`SlaveSide` whose every tick is also handed to a :class:`SessionRecorder`.

    It is the side a slave process runs with ``--record`` (the loop's ``Side``).

    Args:
        side: the slave's per-tick logic.
        recorder: where its ticks go.
    """

    def __init__(self, side: SlaveSide, recorder: SessionRecorder) -> None:
        self.side = side
        self.recorder = recorder

    def step(self, tick: int, now_s: float, received: list[bytes]) -> bytes:
        """Run the slave's tick, then record the row it applied."""
        side = self.side
        payload = side.step(tick, now_s, received)
        self.recorder.record_side(side)
        side.recording = self.recorder.recording  # the next feedback's RECORDING flag
        return payload

    def prepare(self) -> None:
        """The slave's next-tick preparation (:meth:`SlaveSide.prepare`), as the loop asks."""
        self.side.prepare()
