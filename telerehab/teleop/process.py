"""One side as an OS process: Zenoh session, handshake, the loop, clean stop, statistics."""

from __future__ import annotations

import json
import logging
import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

from telerehab import __version__
from telerehab.config.link import LinkConfig, zenoh_config_for
from telerehab.config.master import MasterConfig
from telerehab.config.slave import SlaveConfig
from telerehab.data import Dataset
from telerehab.link.endpoint import Role
from telerehab.link.receiver import LinkStats
from telerehab.link.zenoh_transport import ZenohTransport
from telerehab.teleop.loop import LoopResult, run_loop
from telerehab.teleop.master_side import MasterSide
from telerehab.teleop.ports import LinkPort, LockstepPort, RealtimePort
from telerehab.teleop.session import build_operator, make_port
from telerehab.teleop.session_recorder import RecordingSlave, SessionRecorder
from telerehab.teleop.slave_side import SlaveSide
from telerehab.timing.clock import ClockMode, make_clock, prepare_realtime_thread
from telerehab.viz.spec import SinkSpec

if TYPE_CHECKING:
    from telerehab.viz.live import LiveSource

_LOG = logging.getLogger(__name__)

FOREVER_S: Final = 365.0 * 86400.0
"""Duration used when none is given: run until Ctrl-C or SIGTERM."""


@contextmanager
def stop_on_signals() -> Iterator[threading.Event]:
    """An event set by SIGINT or SIGTERM while the block runs (then the old handlers return)."""
    stop = threading.Event()

    def handler(signum: int, frame: object) -> None:
        stop.set()

    previous = {sig: signal.signal(sig, handler) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield stop
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


@dataclass(frozen=True, slots=True)
class ProcessReport:
    """What a side prints and saves at the end.

    Attributes:
        role: ``"master"`` or ``"slave"``.
        session_id: the session.
        clock: the clock mode.
        loop: the loop's result (ticks, timing, sections).
        link: the receiver's statistics.
        sent_lost: messages the outgoing impairment dropped.
        holds: times the slave went to safe hold after being engaged (slave only).
        recorded: ids of the episodes the slave finished in its ``--record`` dataset.
        record_errors: recording errors (the control loop went on), one line each.
        record_repairs: what opening the ``--record`` dataset recovered (a killed slave's
            episode), one line each.
    """

    role: Role
    session_id: str
    clock: ClockMode
    loop: LoopResult
    link: LinkStats
    sent_lost: int
    holds: int
    recorded: tuple[str, ...] = ()
    record_errors: tuple[str, ...] = ()
    record_repairs: tuple[str, ...] = ()

    def lines(self) -> list[str]:
        """The end-of-run statistics, as printed."""
        link = self.link
        rejected = ", ".join(
            f"{reason.value} {count}" for reason, count in link.rejected.items() if count
        )
        wall = link.wall_delay if self.clock == "realtime" else link.tick_delay
        which = "wall clock" if self.clock == "realtime" else "ticks"
        return [
            f"{self.role} {self.session_id}: {self.loop.timing.summary()}",
            f"{self.role} {self.session_id}: {self.loop.sections.summary()}",
            f"{self.role} {self.session_id}: link received {link.received}, accepted "
            f"{link.accepted}, dropped {link.dropped}, late {link.late}, out of order "
            f"{link.out_of_order}, rejected {link.rejected_total}"
            + (f" ({rejected})" if rejected else "")
            + f", peer restarts {link.stream_restarts}, sent-side lost {self.sent_lost}",
            f"{self.role} {self.session_id}: one-way delay ({which}) mean {wall.mean_ms:.3f} "
            f"p50 {wall.p50_ms:.3f} p99 {wall.p99_ms:.3f} max {wall.max_ms:.3f} ms over "
            f"{wall.samples} messages"
            + (f"; safe holds {self.holds}" if self.role == "slave" else ""),
        ] + (
            [
                f"{self.role} {self.session_id}: recorded episodes "
                f"{', '.join(self.recorded) or 'none'}"
                + (f"; recording errors: {' | '.join(self.record_errors)}"
                   if self.record_errors else "")
                + (f"; repaired at start: {' | '.join(self.record_repairs)}"
                   if self.record_repairs else "")
            ]
            if self.recorded or self.record_errors or self.record_repairs
            else []
        )

    def to_json(self) -> dict[str, Any]:
        """A JSON-able dict of every figure."""
        link = self.link
        return {
            "role": self.role,
            "session_id": self.session_id,
            "clock": self.clock,
            "ticks": self.loop.ticks,
            "stopped_early": self.loop.stopped,
            "timing": asdict(self.loop.timing),
            "sections": asdict(self.loop.sections),
            "link": {
                "received": link.received,
                "accepted": link.accepted,
                "dropped": link.dropped,
                "late": link.late,
                "out_of_order": link.out_of_order,
                "rejected": {reason.value: n for reason, n in link.rejected.items()},
                "stream_restarts": link.stream_restarts,
                "wall_delay_ms": asdict(link.wall_delay),
                "tick_delay_ms": asdict(link.tick_delay),
                "sent_lost": self.sent_lost,
            },
            "holds": self.holds,
            "recorded_episodes": list(self.recorded),
            "record_errors": list(self.record_errors),
            "record_repairs": list(self.record_repairs),
            "software_version": __version__,
        }


def _handshake(transport: ZenohTransport, port: LinkPort, link: LinkConfig, role: Role) -> None:
    """Wait until the peer subscribes to what this side publishes (lockstep: both ways)."""
    if isinstance(port, LockstepPort):
        key = port.link.out_key
    elif isinstance(port, RealtimePort):
        key = port.endpoint.out_key
    else:  # pragma: no cover - only two port kinds
        raise TypeError(type(port).__name__)
    _LOG.info("%s: waiting up to %.0f s for the peer on %s", role, link.start_timeout_s, key)
    transport.wait_matched(key, link.start_timeout_s)


def _live_source(
    side: MasterSide | SlaveSide,
    master_cfg: MasterConfig | None,
    slave_cfg: SlaveConfig | None,
    mode: ClockMode,
    port: LinkPort,
) -> LiveSource:
    """What the live stream reads of this side (its table, link, joint positions)."""
    from telerehab.viz.live import master_source, slave_source

    if isinstance(side, SlaveSide):
        assert slave_cfg is not None
        return slave_source(side, slave_cfg, mode, lambda: port.lost)
    assert master_cfg is not None
    return master_source(side, master_cfg, mode, lambda: port.lost)


def run_process(
    role: Role,
    *,
    master_cfg: MasterConfig | None = None,
    slave_cfg: SlaveConfig | None = None,
    duration_s: float | None,
    out_dir: Path | None,
    stop: threading.Event,
    participant: int = 0,
    trial: int = 0,
    rerun: SinkSpec | None = None,
    rerun_bind: str = "127.0.0.1",
    record_dir: Path | None = None,
) -> ProcessReport:
    """Run one side until its duration ends or ``stop`` is set; save its signals.

    The slave starts in safe hold and serves whichever master comes (real time: it does not
    wait); the master waits for the slave to subscribe. In lockstep both wait for each other
    and then advance tick by tick.

    Args:
        role: which side.
        master_cfg: the master's config (role ``"master"``).
        slave_cfg: the slave's config (role ``"slave"``).
        duration_s: simulated duration [s]; None runs until stopped.
        out_dir: where to write ``<role>.npz`` and ``<role>_stats.json``; None writes nothing.
        stop: set to end the run cleanly.
        participant: which simulated participant (master; the slave writes it in the
            episodes it records).
        trial: which trial (master).
        rerun: where to stream the side live (None or ``off``: nowhere); the Rerun work runs
            in a worker process fed by a relay thread, never on the control thread.
        rerun_bind: the address ``serve`` listens on.
        record_dir: (slave) a dataset folder, created if missing and recovered if a killed
            slave left an episode in it: every master's demonstration becomes an episode
            (:class:`~telerehab.teleop.session_recorder.SessionRecorder`).

    Returns:
        The report (also logged).

    Raises:
        CertificateError: with ``link.security`` on, before anything starts, if this side's
            CA, certificate or key is missing or wrong (for its role, its session, now).
    """
    side: MasterSide | SlaveSide
    if role == "master":
        assert master_cfg is not None
        cfg_link, clock_cfg = master_cfg.link, master_cfg.clock
        period_s, seed = master_cfg.timestep_s, master_cfg.seed
    else:
        assert slave_cfg is not None
        cfg_link, clock_cfg = slave_cfg.link, slave_cfg.clock
        period_s, seed = slave_cfg.sim.timestep_s, slave_cfg.seed
    zenoh_cfg = zenoh_config_for(cfg_link, role)  # first: a wrong certificate starts nothing
    mode = clock_cfg.mode
    realtime = mode == "realtime"
    total_s = FOREVER_S if duration_s is None else duration_s
    n_ticks = round(total_s / period_s)
    capacity = n_ticks if duration_s is not None else round(3600.0 / period_s)
    if role == "master":
        assert master_cfg is not None
        operator = build_operator(master_cfg, participant=participant, trial=trial)
        side = MasterSide(master_cfg, operator, realtime=realtime, capacity_ticks=capacity)
    else:
        assert slave_cfg is not None
        side = SlaveSide(slave_cfg, realtime=realtime, capacity_ticks=capacity)
    recorder: SessionRecorder | None = None
    repairs: tuple[str, ...] = ()
    loop_side: MasterSide | SlaveSide | RecordingSlave = side
    if record_dir is not None and isinstance(side, SlaveSide):
        assert slave_cfg is not None
        dataset = Dataset.create(record_dir, exist_ok=True)  # recovers a killed slave's episode
        repairs = dataset.repairs
        for repair in repairs:
            _LOG.warning("slave: dataset %s: %s", record_dir, repair)
        recorder = SessionRecorder(dataset, slave_cfg, participant=participant)
        loop_side = RecordingSlave(side, recorder)
        _LOG.info("slave: recording every demonstration into %s", record_dir)
    live = None
    if rerun is not None and rerun.enabled:
        from telerehab.viz.live import LiveStream

        live = LiveStream(rerun, session_id=cfg_link.session_id, label=role, bind=rerun_bind)
    transport = ZenohTransport(zenoh_cfg)
    port: LinkPort | None = None
    try:
        port = make_port(transport, cfg_link, role, mode, period_s, seed)
        if role == "master" or not realtime:
            _handshake(transport, port, cfg_link, role)
        clock = make_clock(mode, period_s, clock_cfg.on_time_tolerance_s)
        if realtime:
            _LOG.info("%s: real-time tuning: %s", role, ", ".join(prepare_realtime_thread()))
        if live is not None:
            # Started after the tuning, the relay thread inherits the loop's priority: holding
            # the GIL, it must not be preempted by other work while the loop waits for it.
            live.attach(_live_source(side, master_cfg, slave_cfg, mode, port))
        result = run_loop(loop_side, port, clock, n_ticks, stop)
    finally:
        if port is not None:
            port.close()
        transport.close()
        if live is not None:
            live.close()
        if recorder is not None:
            recorder.close()
    report = ProcessReport(
        role=role,
        session_id=cfg_link.session_id,
        clock=mode,
        loop=result,
        link=side.stats(),
        sent_lost=port.lost,
        holds=side.holds if isinstance(side, SlaveSide) else 0,
        recorded=tuple(i.episode_id for i in recorder.finished) if recorder else (),
        record_errors=tuple(recorder.errors) if recorder else (),
        record_repairs=repairs,
    )
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        meta = {
            "role": role,
            "session_id": cfg_link.session_id,
            "clock": mode,
            "seed": seed,
            "period_s": period_s,
            "software_version": __version__,
            "config": asdict(master_cfg if role == "master" else slave_cfg),  # type: ignore[arg-type]
        }
        side.table.save_npz(out_dir / f"{role}.npz", meta)
        stats = report.to_json()
        if isinstance(side, SlaveSide):
            stats["hold_events"] = side.hold_events
        (out_dir / f"{role}_stats.json").write_text(json.dumps(stats, indent=2, sort_keys=True))
    return report

