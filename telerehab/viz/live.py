"""Live logging of a running side: a light relay thread here, the Rerun work in a worker process.

The control thread only appends each tick to its preallocated signal table, as it does anyway.
A relay thread of this process wakes at the display rate (30 Hz), snapshots the slave's joint
positions, and every other wake (≈ 67 ms) sends the table rows appended since its last visit,
the snapshots, link statistics (every third send) and new events, as raw float64 frames
(:mod:`telerehab.viz.protocol`), down a pipe to ``python -m telerehab.viz.worker``, which owns
the Rerun recording stream and does all the logging.

The Rerun work runs in another process because the SDK holds the GIL long enough to make a 1 kHz
loop in the same process start late (docs/design.md, "Live logging").
"""

from __future__ import annotations

import json
import logging

try:
    import fcntl
except ImportError:  # pragma: no cover - not on Windows
    fcntl = None  # type: ignore[assignment]
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Final, Protocol

import numpy as np
from numpy.typing import NDArray

from telerehab.errors import ConfigError
from telerehab.viz import entities
from telerehab.viz.protocol import FrameKind, PatientDraw, SourceInfo, encode_header
from telerehab.viz.sink import recording_id_for_session
from telerehab.viz.spec import SinkSpec
from telerehab.viz.viewer import has_display

if TYPE_CHECKING:
    from telerehab.config.master import MasterConfig
    from telerehab.config.slave import SlaveConfig
    from telerehab.link.receiver import LinkStats
    from telerehab.robot.side import SlaveSide
    from telerehab.teleoperator.side import MasterSide

_LOG = logging.getLogger(__name__)

F64 = NDArray[np.float64]

DISPLAY_HZ: Final = 30.0
"""How often the relay wakes and snapshots the 3-D state (wall clock) [Hz]."""
LIVE_SIGNAL_HZ: Final = 100.0
"""Rate of the signal series sent to a viewer (``spawn``, ``connect``, ``serve``) [Hz]; a file
(``save``) gets every tick."""
SEND_EVERY: Final = 2
"""The relay sends every this many wakes (≈ 67 ms)."""
STATS_EVERY: Final = 3
"""Link statistics go with every this many sends (≈ 200 ms: they cost O(window) to compute)."""
_MAX_ROWS_PER_FRAME: Final = 20_000
_CLOSE_TIMEOUT_S: Final = {"save": 120.0}
"""How long :meth:`LiveStream.close` waits for the worker [s]: long for a file (nothing may be
lost), short for a viewer (a session must not hang at its end on a slow network)."""
_CLOSE_LIVE_TIMEOUT_S: Final = 20.0
_PIPE_BYTES: Final = 1 << 20


class TableView(Protocol):
    """What the relay reads of a signal table (``telerehab.data.signals.SignalTable``)."""

    columns: tuple[str, ...]
    data: NDArray[np.float64]
    rows: int


@dataclass(frozen=True, slots=True)
class LiveSource:
    """One side to stream: its table and what else the relay may read of it.

    Attributes:
        info: the description sent first (columns, period, scene, ...).
        table: the side's signal table, appended to by the control thread.
        link_stats: the side's receiver statistics (called every ~200 ms), or None.
        sent_lost: messages its outgoing impairment dropped so far, or None.
        qpos: a copy of the simulation's joint positions (slave), or None.
        events: the side's append-only list of (sim time [s], text), or None.
    """

    info: SourceInfo
    table: TableView
    link_stats: Callable[[], LinkStats] | None = None
    sent_lost: Callable[[], int] | None = None
    qpos: Callable[[], F64] | None = None
    events: Sequence[tuple[float, str]] | None = None


@dataclass(slots=True)
class _Cursor:
    """The relay's progress through one source (touched by the relay thread only)."""

    source: LiveSource
    stamp_columns: tuple[int, int, int]
    sent_rows: int = 0
    sent_events: int = 0
    snapshot_rows: int = 0
    stamps: list[tuple[float, float, float]] = field(default_factory=list)
    poses: list[F64] = field(default_factory=list)

    @classmethod
    def of(cls, source: LiveSource) -> _Cursor:
        columns = source.table.columns
        stamp = (columns.index("tick"), columns.index("time_s"), columns.index("wall_time_s"))
        return cls(source, stamp)


def slave_source(
    side: SlaveSide, cfg: SlaveConfig, clock: str, sent_lost: Callable[[], int] | None = None
) -> LiveSource:
    """The live source of a slave side (its table, link, joint positions, safe-hold events)."""
    sim = side.station.sim
    data = sim.data
    patient = cfg.patient

    def qpos() -> F64:
        # Called from the relay thread at 30 Hz while the control thread steps the simulation:
        # the copy is taken at once (8 floats) and drawn later; MuJoCo may be writing qpos as
        # it is copied (mj_step releases the GIL), which at worst mixes two consecutive steps
        # 1 ms apart in one display frame. Nothing in the tick waits for or on it.
        out: F64 = data.qpos.copy()
        return out

    return LiveSource(
        info=SourceInfo(
            role="slave",
            columns=tuple(side.table.columns),
            period_s=side.dt_s,
            clock=clock,
            scene=cfg.sim.scene,
            patient=PatientDraw(
                enabled=patient.enabled and sim.has_drawer,
                stiffness_n_m=patient.stiffness_n_m,
                rest_position_m=patient.rest_position_m,
                active_effort_n=patient.active_effort_n,
            )
            if sim.has_drawer
            else None,
        ),
        table=side.table,
        link_stats=side.stats,
        sent_lost=sent_lost,
        qpos=qpos,
        events=side.hold_events,
    )


def master_source(
    side: MasterSide, cfg: MasterConfig, clock: str, sent_lost: Callable[[], int] | None = None
) -> LiveSource:
    """The live source of a master side (its table, link, device)."""
    return LiveSource(
        info=SourceInfo(
            role="master",
            columns=tuple(side.table.columns),
            period_s=side.dt_s,
            clock=clock,
            device_workspace_m=(cfg.device.workspace_m[0], cfg.device.workspace_m[1]),
        ),
        table=side.table,
        link_stats=side.stats,
        sent_lost=sent_lost,
    )


def _widen_pipe(proc: subprocess.Popen[bytes]) -> None:
    """Give the worker's stdin pipe 1 MiB (Linux; 64 KiB otherwise): ~7 s of a side's rows.

    While the worker starts (imports, scene), the relay's writes then do not block, so it keeps
    its 30 Hz snapshots; a blocked write holds no GIL either way.
    """
    set_size = getattr(fcntl, "F_SETPIPE_SZ", None) if fcntl is not None else None
    if set_size is None or proc.stdin is None:
        return
    try:
        fcntl.fcntl(proc.stdin.fileno(), set_size, _PIPE_BYTES)
    except OSError as exc:
        _LOG.info("viz pipe stays at its default size: %s", exc)


def _link_vector(stats: LinkStats, realtime: bool, lost: int) -> list[float]:
    delay = stats.wall_delay if realtime else stats.tick_delay
    values = {
        "received": stats.received,
        "accepted": stats.accepted,
        "dropped": stats.dropped,
        "late": stats.late,
        "out_of_order": stats.out_of_order,
        "rejected": stats.rejected_total,
        "stream_restarts": stats.stream_restarts,
        "sent_lost": lost,
        "delay_p50_ms": delay.p50_ms,
        "delay_p99_ms": delay.p99_ms,
        "delay_max_ms": delay.max_ms,
    }
    return [float(values[name]) for name in entities.LINK_FIELDS]


class LiveStream:
    """Streams running sides to Rerun without touching their control loops.

    Args:
        spec: where to (not ``off``).
        session_id: the session (the recording id: both processes land in one recording).
        label: who streams (``"slave"``, ``"master"``, ``"teleop"``): fills ``{role}`` in a
            save path and names the worker in messages.
        bind: the address ``serve`` listens on.
        signal_hz: rate of the signal series [Hz], 0 for every tick; default every tick for a
            file and :data:`LIVE_SIGNAL_HZ` for a viewer (a display needs no 1 kHz, and a
            patient's uplink should not carry ~1 MB/s of it).

    Raises:
        ConfigError: ``off``, or ``spawn`` on a host without a display.
    """

    def __init__(
        self,
        spec: SinkSpec,
        *,
        session_id: str,
        label: str,
        bind: str = "127.0.0.1",
        signal_hz: float | None = None,
    ) -> None:
        if not spec.enabled:
            raise ConfigError("LiveStream: --rerun off streams nothing")
        if spec.mode == "spawn" and not has_display():
            raise ConfigError(
                f"--rerun spawn ({label}): no display here (DISPLAY and WAYLAND_DISPLAY are "
                "unset); use save=PATH, serve (then a browser) or connect=URL"
            )
        self.label = label
        if signal_hz is None:
            signal_hz = 0.0 if spec.mode == "save" else LIVE_SIGNAL_HZ
        self.signal_hz = signal_hz
        self.close_timeout_s = _CLOSE_TIMEOUT_S.get(spec.mode, _CLOSE_LIVE_TIMEOUT_S)
        self._cursors: list[_Cursor] = []
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self._dead = False
        self._closed = False
        self._proc: subprocess.Popen[bytes] = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "telerehab.viz.worker",
                "--spec",
                spec.to_text(),
                "--recording-id",
                recording_id_for_session(session_id),
                "--role",
                label,
                "--bind",
                bind,
                "--signal-hz",
                str(signal_hz),
            ],
            stdin=subprocess.PIPE,
        )
        _widen_pipe(self._proc)

    # ----------------------------------------------------------------------------- public
    def attach(self, *sources: LiveSource) -> None:
        """Describe the sides to the worker and start relaying them (call once)."""
        if self._thread is not None:
            raise RuntimeError("LiveStream.attach: already attached")
        for index, source in enumerate(sources):
            self._cursors.append(_Cursor.of(source))
            self._send(b"H", index, source.info.to_json())
        self._thread = threading.Thread(target=self._run, name=f"viz-relay-{self.label}",
                                        daemon=True)
        self._thread.start()

    def close(self, timeout_s: float | None = None) -> None:
        """Send what is left, let the worker finish the recording, wait for it (idempotent).

        Args:
            timeout_s: how long to wait for the worker [s] (default :attr:`close_timeout_s`:
                120 s for a file, 20 s for a viewer); it is killed after that.
        """
        if self._closed:
            return
        timeout_s = self.close_timeout_s if timeout_s is None else timeout_s
        self._closed = True
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        for index in range(len(self._cursors)):
            self._send_source(index, with_stats=True)
        self._send(b"E", 0)
        proc = self._proc
        try:
            if proc.stdin is not None:
                proc.stdin.close()
        except OSError:
            pass
        try:
            code = proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
            _LOG.warning("viz worker (%s) did not finish within %.0f s; killed", self.label,
                         timeout_s)
            return
        if code != 0:
            _LOG.warning("viz worker (%s) exited with code %d", self.label, code)

    # ----------------------------------------------------------------------------- relay
    def _run(self) -> None:
        """The relay thread: snapshot at the display rate, send every other wake."""
        period_s = 1.0 / DISPLAY_HZ
        wake = 0
        sends = 0
        next_s = time.monotonic()
        while not self._dead:
            # Absolute deadlines; after a stall (a slow worker, a busy host) start afresh
            # rather than catching up with a burst of snapshots.
            next_s = max(next_s + period_s, time.monotonic())
            if self._stop.wait(max(0.0, next_s - time.monotonic())):
                return
            for cursor in self._cursors:
                self._snapshot(cursor)
            wake += 1
            if wake % SEND_EVERY == 0:
                sends += 1
                for index in range(len(self._cursors)):
                    self._send_source(index, with_stats=sends % STATS_EVERY == 0)

    @staticmethod
    def _snapshot(cursor: _Cursor) -> None:
        """The 3-D state now, stamped with the newest row's tick and times."""
        source = cursor.source
        if source.qpos is None:
            return
        table = source.table
        n = table.rows
        if n == 0:
            return
        if n == cursor.snapshot_rows:  # the loop has not moved since the last snapshot
            return
        cursor.snapshot_rows = n
        row = table.data[n - 1]
        tick, time_s, wall = cursor.stamp_columns
        cursor.stamps.append((row.item(tick), row.item(time_s), row.item(wall)))
        cursor.poses.append(source.qpos())

    def _send_source(self, index: int, *, with_stats: bool) -> None:
        """Send one source's new rows, snapshots, events and (``with_stats``) link figures."""
        cursor = self._cursors[index]
        source = cursor.source
        table = source.table
        n = table.rows
        first = cursor.sent_rows
        for start in range(first, n, _MAX_ROWS_PER_FRAME):
            # Whole rows of a C-ordered table: a contiguous block, written without a copy.
            block = table.data[start : min(n, start + _MAX_ROWS_PER_FRAME)]
            self._send(b"R", index, block.data)
        cursor.sent_rows = n
        if cursor.poses:
            poses = np.column_stack([np.array(cursor.stamps), np.stack(cursor.poses)])
            cursor.stamps.clear()
            cursor.poses.clear()
            self._send(b"P", index, poses.data)
        if n == 0:
            return
        tick_col, time_col, wall_col = cursor.stamp_columns
        last = table.data[n - 1]
        stamp = [float(last[tick_col]), float(last[time_col]), float(last[wall_col])]
        if source.events is not None and len(source.events) > cursor.sent_events:
            new = list(source.events[cursor.sent_events :])
            cursor.sent_events += len(new)
            times = table.data[first:n, time_col]
            for time_s, text in new:
                # The event's row: the first of this block at or after its sim time.
                row = table.data[first + min(int(np.searchsorted(times, time_s)), times.size - 1)]
                row_stamp = stamp if times.size == 0 else [float(row[tick_col]), time_s,
                                                           float(row[wall_col])]
                engaged = text == "engaged"
                event = {
                    "tick": row_stamp[0],
                    "time_s": time_s,
                    "wall_time_s": row_stamp[2],
                    "level": "INFO" if engaged else "WARN",
                    "text": "engaged: following the master" if engaged else f"safe hold ({text})",
                }
                self._send(b"T", index, json.dumps(event).encode())
        if with_stats and source.link_stats is not None:
            lost = source.sent_lost() if source.sent_lost is not None else 0
            vector = stamp + _link_vector(source.link_stats(), source.info.clock == "realtime",
                                          lost)
            self._send(b"S", index, np.array(vector, dtype=np.float64).tobytes())

    def _send(self, kind: FrameKind, source: int, payload: bytes | memoryview = b"") -> None:
        """Write one frame; if the worker is gone, warn once and stop streaming."""
        if self._dead:
            return
        stdin = self._proc.stdin
        assert stdin is not None
        with self._lock:
            try:
                size = payload.nbytes if isinstance(payload, memoryview) else len(payload)
                stdin.write(encode_header(kind, source, size))
                stdin.write(payload)
                stdin.flush()
            except (BrokenPipeError, OSError, ValueError) as exc:
                self._dead = True
                _LOG.warning("viz worker (%s) is gone (%s); visualisation stopped", self.label,
                             exc)


class PairAttach:
    """``run_pair``'s ``on_tick``: attaches both sides of a one-process session on the first tick.

    The sides are built inside ``run_pair``; this hook sees them first on tick 0 and from then
    on returns at once (one attribute test per tick).

    Args:
        live: the stream.
        master_cfg: the master's config.
        slave_cfg: the slave's config.
        clock: the clock mode.
    """

    def __init__(
        self, live: LiveStream, master_cfg: MasterConfig, slave_cfg: SlaveConfig, clock: str
    ) -> None:
        self.live = live
        self.master_cfg = master_cfg
        self.slave_cfg = slave_cfg
        self.clock = clock
        self.attached = False

    def __call__(self, tick: int, master: MasterSide, slave: SlaveSide) -> None:
        """Attach on the first call."""
        if self.attached:
            return
        self.attached = True
        self.live.attach(
            slave_source(slave, self.slave_cfg, self.clock),
            master_source(master, self.master_cfg, self.clock),
        )
