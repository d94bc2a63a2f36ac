"""What both side programs share: stop on signals, one side's Zenoh run, its report and files."""

from __future__ import annotations

import json
import logging
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

from telerehab import __version__
from telerehab.config.link import ClockConfig, LinkConfig, zenoh_config_for
from telerehab.data.signals import SignalTable
from telerehab.errors import TelerehabError
from telerehab.link.endpoint import Role
from telerehab.link.ports import LinkPort, LockstepPort, RealtimePort, make_port
from telerehab.link.receiver import LinkStats
from telerehab.link.zenoh_transport import ZenohTransport
from telerehab.timing.clock import ClockMode, make_clock, prepare_realtime_thread
from telerehab.timing.loop import LoopResult, run_loop
from telerehab.timing.loop import Side as LoopSide

if TYPE_CHECKING:
    from telerehab.viz.live import LiveSource, LiveStream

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


def handshake(transport: ZenohTransport, port: LinkPort, link: LinkConfig, role: Role) -> None:
    """Wait until the peer subscribes to what this side publishes (lockstep: both ways)."""
    if isinstance(port, LockstepPort):
        key = port.link.out_key
    elif isinstance(port, RealtimePort):
        key = port.endpoint.out_key
    else:  # pragma: no cover - only two port kinds
        raise TypeError(type(port).__name__)
    _LOG.info("%s: waiting up to %.0f s for the peer on %s", role, link.start_timeout_s, key)
    transport.wait_matched(key, link.start_timeout_s)


def run_side(
    role: Role,
    side: LoopSide,
    *,
    link: LinkConfig,
    clock: ClockConfig,
    period_s: float,
    seed: int,
    n_ticks: int,
    stop: threading.Event,
    live: LiveStream | None = None,
    live_source: Callable[[LinkPort], LiveSource] | None = None,
) -> tuple[LoopResult, int]:
    """Open this side's Zenoh session, meet the peer, run the loop, close everything.

    The slave starts in safe hold and serves whichever master comes (real time: it does not
    wait); the master waits for the slave to subscribe. In lockstep both wait for each other
    and then advance tick by tick.

    Args:
        role: which side (names its keys and its impairment stream).
        side: what the loop steps each tick.
        link: the side's link config.
        clock: the side's clock config.
        period_s: the loop period [s].
        seed: the session seed.
        n_ticks: ticks to run unless ``stop`` is set first.
        stop: set to end the run cleanly.
        live: the live Rerun stream, attached after the real-time tuning; None: none.
        live_source: what the live stream reads of this side, given its port.

    Returns:
        The loop's result and the messages the outgoing impairment dropped.

    Raises:
        CertificateError: with ``link.security`` on, before anything starts, if this side's
            CA, certificate or key is missing or wrong (for its role, its session, now).
    """
    zenoh_cfg = zenoh_config_for(link, role)  # first: a wrong certificate starts nothing
    realtime = clock.mode == "realtime"
    transport = ZenohTransport(zenoh_cfg)
    port: LinkPort | None = None
    try:
        port = make_port(transport, link, role, clock.mode, period_s, seed)
        if role == "master" or not realtime:
            handshake(transport, port, link, role)
        loop_clock = make_clock(clock.mode, period_s, clock.on_time_tolerance_s)
        if realtime:
            _LOG.info("%s: real-time tuning: %s", role, ", ".join(prepare_realtime_thread()))
        if live is not None and live_source is not None:
            # Started after the tuning, the relay thread inherits the loop's priority: holding
            # the GIL, it must not be preempted by other work while the loop waits for it.
            live.attach(live_source(port))
        result = run_loop(side, port, loop_clock, n_ticks, stop)
    finally:
        if port is not None:
            port.close()
        transport.close()
    return result, port.lost


def tick_budget(duration_s: float | None, period_s: float) -> tuple[int, int]:
    """Ticks to run and rows to allocate for a run of ``duration_s`` (None: until stopped).

    Returns:
        ``(n_ticks, capacity_ticks)``; an open-ended run keeps its last hour of rows.
    """
    total_s = FOREVER_S if duration_s is None else duration_s
    n_ticks = round(total_s / period_s)
    return n_ticks, n_ticks if duration_s is not None else round(3600.0 / period_s)


def save_side(
    out_dir: Path,
    report: ProcessReport,
    table: SignalTable,
    *,
    seed: int,
    period_s: float,
    config: object,
    extra_stats: dict[str, Any] | None = None,
) -> None:
    """Write ``<role>.npz`` (the signals, metadata with the config) and ``<role>_stats.json``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    role = report.role
    meta = {
        "role": role,
        "session_id": report.session_id,
        "clock": report.clock,
        "seed": seed,
        "period_s": period_s,
        "software_version": __version__,
        "config": asdict(config),  # type: ignore[call-overload]
    }
    table.save_npz(out_dir / f"{role}.npz", meta)
    stats = report.to_json()
    stats.update(extra_stats or {})
    (out_dir / f"{role}_stats.json").write_text(json.dumps(stats, indent=2, sort_keys=True))


def program_main(verbose: bool, run: Callable[[threading.Event], ProcessReport]) -> int:
    """The body of a side program: logging, a stop event set by SIGINT/SIGTERM, the report.

    Args:
        verbose: log at INFO level (else ERROR).
        run: runs the side until the event is set or its duration ends.

    Returns:
        The exit code: 0, 2 on a project error (one line), 130 on Ctrl-C.
    """
    logging.basicConfig(level=logging.INFO if verbose else logging.ERROR,
                        format="%(levelname)s %(name)s: %(message)s")

    def body() -> int:
        with stop_on_signals() as stop:
            report = run(stop)
        for line in report.lines():
            print(line, flush=True)
        return 0

    return guarded_main(body)


def guarded_main(run: Callable[[], int]) -> int:
    """Run a program's body; a project error exits 2 with one clear line, Ctrl-C exits 130."""
    try:
        return run()
    except TelerehabError as exc:
        print(f"telerehab: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("telerehab: interrupted", file=sys.stderr)
        return 130
