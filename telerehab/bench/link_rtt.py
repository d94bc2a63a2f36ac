"""Round-trip time of the link against a bare Zenoh ping-pong of the same size, in the same run.

Two OS processes on loopback: this one pings, a child started with ``python -m
telerehab.bench.link_rtt echo-raw|echo-link`` answers. The raw pair moves opaque bytes with
plain ``zenoh`` sessions; the link pair goes through the project's link: ``encode``,
:class:`~telerehab.link.endpoint.LinkEndpoint` (zero impairment, sent and released at once),
:class:`~telerehab.link.zenoh_transport.ZenohTransport`, and a
:class:`~telerehab.link.receiver.LinkReceiver` that decodes and checks every message on each side.

Both pairs use the same Zenoh settings (peer mode, one ``tcp/127.0.0.1`` endpoint, multicast
scouting off, express publishers, BLOCK congestion control, FIFO subscriber channels, the same
key expressions), the same threads (here: the main thread, a stdout reader and a watchdog; in
the child: the main thread and a stdin reader; all but the main threads asleep in blocking
calls) and the same receive pattern: a blocking ``recv()`` on the FIFO channel from the main
thread (for the link,
:meth:`~telerehab.link.zenoh_transport.ZenohSubscription.recv_blocking`), which was faster here
than a callback relaying through a queue, and much faster than polling on a two-core host.

The difference between the two medians is the link's Python work (encode, the endpoint,
decode and checks on both sides, building the feedback). Measured inside both processes on a
two-core VM, that work takes two to three times as long per round trip as in a hot loop: it
runs right after each wake-up, on caches and branch predictors churned by the other process's
interpreter, Zenoh's threads and the kernel, so the ratio depends on how busy the host is.
"""

import argparse
import json
import logging
import os
import queue
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from types import FrameType, TracebackType
from typing import Final, Literal, Self

import numpy as np
import zenoh
from numpy.typing import NDArray

from telerehab.errors import ConfigError, LinkTimeoutError, TelerehabError, TransportError
from telerehab.link.codec import encode
from telerehab.link.endpoint import LinkEndpoint
from telerehab.link.impairment import Impairment, ImpairmentConfig
from telerehab.link.keys import command_key, feedback_key
from telerehab.link.messages import (
    MAX_MESSAGE_BYTES,
    SCHEMA_VERSION,
    CommandFlags,
    CommandMsg,
    FeedbackMsg,
)
from telerehab.link.receiver import LinkReceiver, ReceiverConfig
from telerehab.link.transport import DEFAULT_SUBSCRIPTION_CAPACITY, Subscription
from telerehab.link.zenoh_transport import ZenohConfig, ZenohSubscription, ZenohTransport

_LOG = logging.getLogger(__name__)

EchoRole = Literal["echo-raw", "echo-link"]
"""The child's job: republish raw bytes, or answer each command with a feedback message."""
ECHO_ROLES: Final[tuple[EchoRole, ...]] = ("echo-raw", "echo-link")

SESSION_ID: Final = "rtt-bench"
"""Session id of the benchmark; the raw pair uses the same key expressions as the link."""
LOOPBACK_HOST: Final = "127.0.0.1"
SEQ_START: Final = 1 << 16
"""First seq and tick sent: from here msgpack writes them as uint32, so every message of a run
encodes to the same length."""
PING_INDEX_BYTES: Final = 8
"""A raw ping starts with its index (little-endian), so a stale reply is told from the right one."""
START_TIMEOUT_S: Final = 30.0
"""Longest wait for the child to start and for the publishers to match, each [s]."""
REPLY_TIMEOUT_S: Final = 5.0
"""Longest wait for one reply before the ping-pong is abandoned [s]."""
EXIT_TIMEOUT_S: Final = 5.0
"""Longest wait for the child to exit after its stdin is closed, then after SIGTERM [s]."""
WATCHDOG_PERIOD_S: Final = 0.1
"""How often the watchdog checks the child and the reply count [s]."""
DEFAULT_BLOCKS: Final = 4
"""Blocks of :func:`run_rtt_bench`: raw and link alternate block by block (ABBA order)."""
RTT_RATIO_TARGET: Final = 1.5
"""Target of link median RTT / raw Zenoh median RTT."""
MAX_PORT: Final = 65535

_MODULE: Final = "telerehab.bench.link_rtt"
_READY: Final = "ready"
_MATCHED: Final = "matched"
_DONE: Final = "done"
_MATCH_POLL_S: Final = 0.002
_STDIN_CHUNK_BYTES: Final = 4096


class _StopRequested(Exception):
    """SIGTERM, or the end of stdin: the parent wants the echo child to stop."""


@dataclass(frozen=True, slots=True)
class RttStats:
    """Round-trip-time figures of one ping-pong measurement.

    Attributes:
        samples: number of round trips measured (warm-up excluded).
        payload_bytes: length of each ping [bytes].
        median_us: median round-trip time [µs].
        p90_us: 90th percentile [µs].
        p99_us: 99th percentile [µs].
        mean_us: mean [µs].
    """

    samples: int
    payload_bytes: int
    median_us: float
    p90_us: float
    p99_us: float
    mean_us: float

    @classmethod
    def from_rtt_ns(cls, rtt_ns: NDArray[np.int64], payload_bytes: int) -> "RttStats":
        """Compute the figures from raw round-trip times.

        Args:
            rtt_ns: round-trip times, shape (n,), n >= 1 [ns].
            payload_bytes: length of each ping [bytes].

        Returns:
            The figures.

        Raises:
            ConfigError: if ``rtt_ns`` is empty.
        """
        if rtt_ns.shape[0] == 0:
            raise ConfigError("RttStats needs at least one round-trip time; got none")
        rtt_us = rtt_ns.astype(np.float64) * 1e-3
        median_us, p90_us, p99_us = np.percentile(rtt_us, [50.0, 90.0, 99.0])
        return cls(
            samples=int(rtt_us.shape[0]),
            payload_bytes=payload_bytes,
            median_us=float(median_us),
            p90_us=float(p90_us),
            p99_us=float(p99_us),
            mean_us=float(rtt_us.mean()),
        )


@dataclass(frozen=True, slots=True)
class PingPongRun:
    """What one ping-pong run measured and what both ends counted.

    Attributes:
        rtt_ns: round-trip time of each measured ping, shape (n_samples,) [ns].
        payload_bytes: length of every ping [bytes] (for the link: the encoded command).
        reply_bytes: length of every reply [bytes] (the ping's for the raw echo, the encoded
            feedback's for the link).
        replies_accepted: replies the parent checked and accepted, warm-up included.
        echo_received: pings the child received.
        echo_accepted: pings the child accepted (for the link: decoded and passed every check
            of its :class:`LinkReceiver`; the raw echo checks nothing and accepts all).
        echo_rejected: pings the child rejected.
    """

    rtt_ns: NDArray[np.int64]
    payload_bytes: int
    reply_bytes: int
    replies_accepted: int
    echo_received: int
    echo_accepted: int
    echo_rejected: int

    def stats(self) -> RttStats:
        """The round-trip-time figures of this run."""
        return RttStats.from_rtt_ns(self.rtt_ns, self.payload_bytes)


@dataclass(slots=True)
class _EchoCounts:
    """What an echo child counted; printed on its ``done`` line."""

    received: int = 0
    accepted: int = 0
    rejected: int = 0
    replied: int = 0


class _EchoChild:
    """A running echo child: its stdout lines are read by a thread; closing its stdin stops it."""

    def __init__(self, role: EchoRole, port: int, session_id: str) -> None:
        self._role = role
        self._proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                _MODULE,
                role,
                "--port",
                str(port),
                "--session-id",
                session_id,
            ],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )
        self._lines: queue.SimpleQueue[str | None] = queue.SimpleQueue()
        self._reader = threading.Thread(target=self._read_lines, name=f"{role}-stdout", daemon=True)
        self._reader.start()

    @property
    def returncode(self) -> int | None:
        """The child's exit code; None while it runs."""
        return self._proc.poll()

    def expect(self, word: str, timeout_s: float) -> list[str]:
        """Wait for a stdout line whose first word is ``word``; other lines are logged.

        Args:
            word: the first word of the line awaited.
            timeout_s: longest wait [s].

        Returns:
            The line's other words.

        Raises:
            LinkTimeoutError: if no such line came within ``timeout_s``.
            TransportError: if the child closed its stdout (exited) first.
        """
        deadline_s = time.monotonic() + timeout_s
        while True:
            remaining_s = deadline_s - time.monotonic()
            try:
                line = self._lines.get(timeout=max(remaining_s, 0.0))
            except queue.Empty:
                raise LinkTimeoutError(
                    f"{self._role} child (pid {self._proc.pid}) did not print {word!r} "
                    f"within timeout_s={timeout_s}"
                ) from None
            if line is None:
                raise TransportError(
                    f"{self._role} child exited with rc={self._proc.wait()} "
                    f"before printing {word!r} (see its stderr)"
                )
            fields = line.split()
            if fields and fields[0] == word:
                return fields[1:]
            _LOG.info("%s child: %s", self._role, line)

    def finish(self, timeout_s: float) -> _EchoCounts:
        """Close the child's stdin, read its counts and wait until it exits.

        Args:
            timeout_s: longest wait for the counts [s].

        Returns:
            The counts the child printed.

        Raises:
            LinkTimeoutError: if the child did not report within ``timeout_s``.
            TransportError: if it exited without reporting, or with a non-zero code.
        """
        self._close_stdin()
        fields = dict(field.split("=", 1) for field in self.expect(_DONE, timeout_s))
        counts = _EchoCounts(**{name: int(value) for name, value in fields.items()})
        returncode = self._proc.wait(timeout_s)
        if returncode != 0:
            raise TransportError(f"{self._role} child exited with rc={returncode}")
        return counts

    def close(self) -> None:
        """Make sure the child is gone: close its stdin, then SIGTERM, then SIGKILL."""
        self._close_stdin()
        try:
            self._proc.wait(EXIT_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            _LOG.warning("%s child did not exit on end of stdin; terminating it", self._role)
            self._proc.terminate()
            try:
                self._proc.wait(EXIT_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait()
        self._reader.join(EXIT_TIMEOUT_S)
        if self._proc.stdout is not None:
            self._proc.stdout.close()

    def _close_stdin(self) -> None:
        stdin = self._proc.stdin
        if stdin is not None and not stdin.closed:
            try:
                stdin.close()
            except BrokenPipeError:
                pass  # the child is gone already; close() reaps it

    def _read_lines(self) -> None:
        stdout = self._proc.stdout
        if stdout is not None:
            for line in stdout:
                self._lines.put(line.rstrip("\n"))
        self._lines.put(None)


class _Watchdog:
    """Interrupts a blocked receive when the child dies or replies stop coming."""

    def __init__(
        self, child: _EchoChild, interrupt: Callable[[], None], reply_timeout_s: float
    ) -> None:
        self._child = child
        self._interrupt = interrupt
        self._reply_timeout_s = reply_timeout_s
        self._beats = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="rtt-watchdog", daemon=True)
        self.reason: str | None = None
        self.timed_out = False

    @property
    def beats(self) -> int:
        """Replies counted so far."""
        return self._beats

    def beat(self) -> None:
        """Count one reply (called by the ping loop, cheap)."""
        self._beats += 1

    def __enter__(self) -> Self:
        self._thread.start()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self._stop.set()
        self._thread.join()

    def _run(self) -> None:
        last_beats = -1
        last_change_s = time.monotonic()
        while not self._stop.wait(WATCHDOG_PERIOD_S):
            now_s = time.monotonic()
            returncode = self._child.returncode
            if returncode is not None:
                self.reason = f"the echo child exited with rc={returncode}"
            elif self._beats != last_beats:
                last_beats, last_change_s = self._beats, now_s
                continue
            elif now_s - last_change_s > self._reply_timeout_s:
                self.reason = f"no reply within reply_timeout_s={self._reply_timeout_s}"
                self.timed_out = True
            else:
                continue
            self._interrupt()
            return


def _interrupted(watchdog: _Watchdog, exc: Exception) -> TelerehabError:
    """The error to raise when the ping loop was woken by the watchdog (or Zenoh failed)."""
    message = f"ping-pong stopped after {watchdog.beats} replies: {watchdog.reason or exc}"
    return LinkTimeoutError(message) if watchdog.timed_out else TransportError(message)


def _endpoint(port: int) -> str:
    return f"tcp/{LOOPBACK_HOST}:{port}"


def _bare_zenoh_config(listen: Sequence[str], connect: Sequence[str]) -> zenoh.Config:
    """A plain Zenoh peer config with the same network keys the link's config sets."""
    config = zenoh.Config()
    config.insert_json5("mode", json.dumps("peer"))
    config.insert_json5("listen/endpoints", json.dumps(list(listen)))
    config.insert_json5("connect/endpoints", json.dumps(list(connect)))
    config.insert_json5("scouting/multicast/enabled", json.dumps(False))
    return config


def _declare_raw_publisher(session: zenoh.Session, key: str) -> zenoh.Publisher:
    """A publisher with the settings of the link's: BLOCK congestion control, express."""
    return session.declare_publisher(
        key, congestion_control=zenoh.CongestionControl.BLOCK, express=True
    )


def _wait_matched(publisher: zenoh.Publisher, key: str, timeout_s: float) -> None:
    """Block until a subscriber matches ``publisher``; see ``ZenohTransport.wait_matched``."""
    deadline_s = time.monotonic() + timeout_s
    # The stub types matching_status as bool; it is a MatchingStatus with a .matching bool.
    while not getattr(publisher.matching_status, "matching", False):
        if time.monotonic() >= deadline_s:
            raise LinkTimeoutError(f"no subscriber matched {key!r} within timeout_s={timeout_s}")
        time.sleep(_MATCH_POLL_S)


def _pick_port(port_base: int | None) -> int:
    """``port_base`` if given (checked), else a TCP port free on the loopback right now."""
    if port_base is not None:
        if type(port_base) is not int or not 1024 <= port_base <= MAX_PORT:
            raise ConfigError(
                f"port_base={port_base!r} is invalid; allowed: an integer in [1024, {MAX_PORT}]"
            )
        return port_base
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind((LOOPBACK_HOST, 0))
        port: int = sock.getsockname()[1]
    return port


def _check_counts(n_samples: int, warmup: int) -> None:
    if type(n_samples) is not int or n_samples < 1:
        raise ConfigError(f"n_samples={n_samples!r} is invalid; allowed: an integer >= 1")
    if type(warmup) is not int or warmup < 0:
        raise ConfigError(f"warmup={warmup!r} is invalid; allowed: an integer >= 0")


def _command(seq: int, session_id: str) -> CommandMsg:
    """The command sent as ping number ``seq - SEQ_START``, stamped with the wall clock now."""
    return CommandMsg(
        schema_version=SCHEMA_VERSION,
        session_id=session_id,
        seq=seq,
        sender_tick=seq,
        sender_time_s=seq * 1e-3,
        sender_wall_time_ns=time.time_ns(),
        position_m=0.1,
        velocity_m_s=0.0,
        energy_in_j=0.0,
        energy_out_j=0.0,
        flags=int(CommandFlags.ENABLE),
    )


def link_command_bytes(session_id: str = SESSION_ID) -> int:
    """Length of every command :func:`ping_pong_link` sends: the payload size of the baseline.

    Args:
        session_id: the session id (its length is part of the message).

    Returns:
        The encoded length [bytes].
    """
    return len(encode(_command(SEQ_START, session_id)))


def ping_pong_raw_zenoh(
    n_samples: int,
    payload_bytes: int,
    *,
    warmup: int = 200,
    port_base: int | None = None,
    session_id: str = SESSION_ID,
) -> PingPongRun:
    """Time sequential ping-pongs of opaque bytes between two plain Zenoh sessions.

    The child (``echo-raw``) listens on ``tcp/127.0.0.1:<port>`` and republishes every
    payload unchanged; this process connects to it and, after both publishers matched, sends
    one ping, blocks until its reply arrives, and records the ``time.perf_counter_ns``
    difference (the put, the reply's ``recv()`` and its copy to ``bytes``).

    Args:
        n_samples: round trips to record.
        payload_bytes: length of each ping, in [8, 1024] [bytes].
        warmup: round trips done first and not recorded.
        port_base: TCP port for the child to listen on; None picks a free one.
        session_id: builds the key expressions (the link's, for a like-for-like baseline).

    Returns:
        The run: round-trip times and what both ends counted.

    Raises:
        ConfigError: if an argument is out of range.
        LinkTimeoutError: if the child did not start, match or answer in time.
        TransportError: if the child died or a reply differed from its ping.
    """
    _check_counts(n_samples, warmup)
    if type(payload_bytes) is not int or not PING_INDEX_BYTES <= payload_bytes <= MAX_MESSAGE_BYTES:
        raise ConfigError(
            f"payload_bytes={payload_bytes!r} is invalid; allowed: an integer in "
            f"[{PING_INDEX_BYTES}, {MAX_MESSAGE_BYTES}]"
        )
    padding = bytes(payload_bytes - PING_INDEX_BYTES)
    pings = [i.to_bytes(PING_INDEX_BYTES, "little") + padding for i in range(warmup + n_samples)]
    port = _pick_port(port_base)
    child = _EchoChild("echo-raw", port, session_id)
    try:
        child.expect(_READY, START_TIMEOUT_S)
        session = zenoh.open(_bare_zenoh_config((), (_endpoint(port),)))
        try:
            ping_key = command_key(session_id)
            publisher = _declare_raw_publisher(session, ping_key)
            subscriber = session.declare_subscriber(
                feedback_key(session_id), zenoh.handlers.FifoChannel(DEFAULT_SUBSCRIPTION_CAPACITY)
            )
            _wait_matched(publisher, ping_key, START_TIMEOUT_S)
            child.expect(_MATCHED, START_TIMEOUT_S)
            with _Watchdog(child, session.close, REPLY_TIMEOUT_S) as watchdog:
                rtt_ns = _raw_ping_loop(publisher, subscriber, pings, warmup, watchdog)
        finally:
            session.close()  # type: ignore[no-untyped-call]  # untyped in stub
        counts = child.finish(EXIT_TIMEOUT_S)
    finally:
        child.close()
    return PingPongRun(
        rtt_ns=rtt_ns,
        payload_bytes=payload_bytes,
        reply_bytes=payload_bytes,
        replies_accepted=len(pings),
        echo_received=counts.received,
        echo_accepted=counts.accepted,
        echo_rejected=counts.rejected,
    )


def _raw_ping_loop(
    publisher: zenoh.Publisher,
    subscriber: "zenoh.Subscriber[zenoh.Handler[zenoh.Sample]]",
    pings: list[bytes],
    warmup: int,
    watchdog: _Watchdog,
) -> NDArray[np.int64]:
    """Send each ping, wait for its echo; round-trip times of the pings after ``warmup`` [ns]."""
    rtt_ns = np.empty(len(pings) - warmup, dtype=np.int64)
    clock = time.perf_counter_ns
    put = publisher.put
    recv = subscriber.recv
    try:
        for i, ping in enumerate(pings):
            t0_ns = clock()
            put(ping)
            reply = recv().payload.to_bytes()
            t1_ns = clock()
            watchdog.beat()
            if reply != ping:
                raise TransportError(
                    f"ping {i}: the echo returned {len(reply)} bytes that differ from the "
                    f"{len(ping)} sent"
                )
            if i >= warmup:
                rtt_ns[i - warmup] = t1_ns - t0_ns
    except zenoh.ZError as exc:
        raise _interrupted(watchdog, exc) from exc
    return rtt_ns


def ping_pong_link(
    n_samples: int,
    *,
    warmup: int = 200,
    port_base: int | None = None,
    session_id: str = SESSION_ID,
) -> PingPongRun:
    """Time sequential command → feedback round trips through the project's link.

    This process is the master, the child (``echo-link``) the slave, each with a
    :class:`ZenohTransport` (FIFO subscriptions, BLOCK congestion control), a
    :class:`LinkEndpoint` with zero impairment (``send`` then ``tick`` at the same ``now``, so
    each message is published at once) and a :class:`LinkReceiver`. A round trip is timed from
    before ``encode`` of the command to after the feedback passed the master's receiver; the
    slave's decode, checks, feedback construction and encode fall inside it.

    Args:
        n_samples: round trips to record.
        warmup: round trips done first and not recorded.
        port_base: TCP port for the child to listen on; None picks a free one.
        session_id: the link's session id.

    Returns:
        The run; ``payload_bytes`` is the encoded command's length (use it for the baseline).

    Raises:
        ConfigError: if an argument is out of range.
        LinkTimeoutError: if the child did not start, match or answer in time.
        TransportError: if the child died, or a feedback was rejected or answered another
            command.
    """
    _check_counts(n_samples, warmup)
    port = _pick_port(port_base)
    child = _EchoChild("echo-link", port, session_id)
    try:
        child.expect(_READY, START_TIMEOUT_S)
        config = ZenohConfig("peer", (), (_endpoint(port),), subscriber_channel="fifo")
        with ZenohTransport(config) as transport:
            endpoint = LinkEndpoint(
                transport,
                session_id,
                "master",
                Impairment(ImpairmentConfig(), np.random.default_rng(0)),
                congestion="block",
            )
            subscription = _blocking(endpoint.subscription)
            receiver = LinkReceiver.for_feedback(ReceiverConfig(session_id=session_id))
            transport.wait_matched(endpoint.out_key, START_TIMEOUT_S)
            child.expect(_MATCHED, START_TIMEOUT_S)
            with _Watchdog(child, transport.interrupt, REPLY_TIMEOUT_S) as watchdog:
                rtt_ns, payload_bytes, reply_bytes = _link_ping_loop(
                    endpoint,
                    subscription,
                    receiver,
                    session_id,
                    warmup + n_samples,
                    warmup,
                    watchdog,
                )
            accepted = receiver.stats().accepted
        counts = child.finish(EXIT_TIMEOUT_S)
    finally:
        child.close()
    return PingPongRun(
        rtt_ns=rtt_ns,
        payload_bytes=payload_bytes,
        reply_bytes=reply_bytes,
        replies_accepted=accepted,
        echo_received=counts.received,
        echo_accepted=counts.accepted,
        echo_rejected=counts.rejected,
    )


def _blocking(subscription: Subscription) -> ZenohSubscription:
    """The subscription as a :class:`ZenohSubscription`, the kind with a blocking receive."""
    if not isinstance(subscription, ZenohSubscription):
        raise TransportError(f"expected a ZenohSubscription, got {type(subscription)}")
    return subscription


def _link_ping_loop(
    endpoint: LinkEndpoint,
    subscription: ZenohSubscription,
    receiver: LinkReceiver[FeedbackMsg],
    session_id: str,
    n_total: int,
    warmup: int,
    watchdog: _Watchdog,
) -> tuple[NDArray[np.int64], int, int]:
    """Send commands, wait for each feedback; RTTs after ``warmup`` [ns] and message lengths.

    Returns:
        The round-trip times [ns], the command's and the feedback's lengths [bytes].
    """
    rtt_ns = np.empty(n_total - warmup, dtype=np.int64)
    clock = time.perf_counter_ns
    monotonic = time.monotonic
    wall_clock = time.time_ns
    recv = subscription.recv_blocking
    payload_bytes = reply_bytes = -1
    try:
        for i in range(n_total):
            seq = SEQ_START + i
            command = _command(seq, session_id)
            t0_ns = clock()
            payload = encode(command)
            now_s = monotonic()
            sent = endpoint.send(payload, now_s)
            endpoint.tick(now_s)
            reply = recv()
            feedback = receiver.receive(reply, wall_time_ns=wall_clock())
            t1_ns = clock()
            watchdog.beat()
            if not sent:
                raise TransportError(f"command seq {seq} was lost by a zero impairment")
            if feedback is None:
                raise TransportError(
                    f"the feedback to command seq {seq} was rejected: {receiver.last_error}"
                )
            if feedback.sender_tick != seq:
                raise TransportError(
                    f"command seq {seq} was answered by a feedback of tick {feedback.sender_tick}"
                )
            if i == 0:
                payload_bytes, reply_bytes = len(payload), len(reply)
            elif len(payload) != payload_bytes or len(reply) != reply_bytes:
                raise TransportError(
                    f"message lengths changed at seq {seq}: command {len(payload)} bytes "
                    f"(first {payload_bytes}), feedback {len(reply)} bytes (first {reply_bytes})"
                )
            if i >= warmup:
                rtt_ns[i - warmup] = t1_ns - t0_ns
    except TransportError as exc:
        if watchdog.reason is None:
            raise  # not woken by the watchdog: a check above failed
        raise _interrupted(watchdog, exc) from exc
    return rtt_ns, payload_bytes, reply_bytes


def measure_raw_zenoh_rtt(
    n_samples: int,
    payload_bytes: int,
    *,
    warmup: int = 200,
    port_base: int | None = None,
) -> RttStats:
    """Round-trip time of a bare two-process Zenoh ping-pong; see :func:`ping_pong_raw_zenoh`.

    Args:
        n_samples: round trips to record.
        payload_bytes: length of each ping, in [8, 1024] [bytes].
        warmup: round trips done first and not recorded.
        port_base: TCP port for the child to listen on; None picks a free one.

    Returns:
        The figures.

    Raises:
        ConfigError, LinkTimeoutError, TransportError: as :func:`ping_pong_raw_zenoh`.
    """
    return ping_pong_raw_zenoh(n_samples, payload_bytes, warmup=warmup, port_base=port_base).stats()


def measure_link_rtt(
    n_samples: int, *, warmup: int = 200, port_base: int | None = None
) -> RttStats:
    """Round-trip time through the project's link; see :func:`ping_pong_link`.

    Args:
        n_samples: round trips to record.
        warmup: round trips done first and not recorded.
        port_base: TCP port for the child to listen on; None picks a free one.

    Returns:
        The figures; ``payload_bytes`` is the encoded command's length.

    Raises:
        ConfigError, LinkTimeoutError, TransportError: as :func:`ping_pong_link`.
    """
    return ping_pong_link(n_samples, warmup=warmup, port_base=port_base).stats()


def run_rtt_bench(
    n_samples: int = 2000,
    warmup: int = 200,
    *,
    n_blocks: int = DEFAULT_BLOCKS,
    port_base: int | None = None,
) -> dict[str, float]:
    """The link's round-trip time against a bare Zenoh ping-pong of the same payload size.

    The two are measured in ``n_blocks`` alternating blocks (raw, link, link, raw, ...), each
    with a fresh child and ``warmup`` unrecorded round trips, so drifts of the machine's load
    weigh on both alike; the samples of all blocks are pooled per kind.

    Args:
        n_samples: round trips recorded per kind, split over the blocks.
        warmup: unrecorded round trips at the start of each block.
        n_blocks: blocks per kind, in [1, n_samples].
        port_base: first TCP port to use (block k uses ``port_base + 2k`` and ``+ 2k + 1``);
            None picks free ports.

    Returns:
        ``raw_*`` and ``link_*`` figures ([µs] and [bytes]), ``samples``,
        ``link_overhead_median_us``, ``rtt_ratio_vs_raw_zenoh`` (link median / raw median),
        ``rtt_p99_ratio_vs_raw_zenoh`` and ``rtt_ratio_target``.

    Raises:
        ConfigError, LinkTimeoutError, TransportError: as the ping-pong functions.
    """
    _check_counts(n_samples, warmup)
    if type(n_blocks) is not int or not 1 <= n_blocks <= n_samples:
        raise ConfigError(
            f"n_blocks={n_blocks!r} is invalid; allowed: an integer in [1, n_samples={n_samples}]"
        )
    payload_bytes = link_command_bytes()
    raw_runs: list[PingPongRun] = []
    link_runs: list[PingPongRun] = []
    for block in range(n_blocks):
        count = n_samples // n_blocks + (1 if block < n_samples % n_blocks else 0)
        raw_port = link_port = None
        if port_base is not None:
            raw_port, link_port = port_base + 2 * block, port_base + 2 * block + 1
        for kind in ("raw", "link") if block % 2 == 0 else ("link", "raw"):
            if kind == "raw":
                raw_runs.append(
                    ping_pong_raw_zenoh(count, payload_bytes, warmup=warmup, port_base=raw_port)
                )
            else:
                link_runs.append(ping_pong_link(count, warmup=warmup, port_base=link_port))
    for run in link_runs:
        if run.payload_bytes != payload_bytes:
            raise TransportError(
                f"the link sent {run.payload_bytes}-byte commands; the baseline used "
                f"{payload_bytes} bytes"
            )
    raw = RttStats.from_rtt_ns(np.concatenate([r.rtt_ns for r in raw_runs]), payload_bytes)
    link = RttStats.from_rtt_ns(np.concatenate([r.rtt_ns for r in link_runs]), payload_bytes)
    out: dict[str, float] = {"samples": float(n_samples), "blocks": float(n_blocks)}
    for name, stats in (("raw", raw), ("link", link)):
        out[f"{name}_payload_bytes"] = float(stats.payload_bytes)
        out[f"{name}_median_us"] = stats.median_us
        out[f"{name}_p90_us"] = stats.p90_us
        out[f"{name}_p99_us"] = stats.p99_us
        out[f"{name}_mean_us"] = stats.mean_us
    out["link_feedback_bytes"] = float(link_runs[0].reply_bytes)
    out["link_overhead_median_us"] = link.median_us - raw.median_us
    out["rtt_ratio_vs_raw_zenoh"] = link.median_us / raw.median_us
    out["rtt_p99_ratio_vs_raw_zenoh"] = link.p99_us / raw.p99_us
    out["rtt_ratio_target"] = RTT_RATIO_TARGET
    return out


def _echo_raw(port: int, session_id: str, counts: _EchoCounts) -> None:
    """Republish every payload received on the command key, unchanged, on the feedback key."""
    session = zenoh.open(_bare_zenoh_config((_endpoint(port),), ()))
    try:
        subscriber = session.declare_subscriber(
            command_key(session_id), zenoh.handlers.FifoChannel(DEFAULT_SUBSCRIPTION_CAPACITY)
        )
        reply_key = feedback_key(session_id)
        publisher = _declare_raw_publisher(session, reply_key)
        print(_READY, flush=True)
        _wait_matched(publisher, reply_key, START_TIMEOUT_S)
        print(_MATCHED, flush=True)
        recv = subscriber.recv
        put = publisher.put
        while True:
            put(recv().payload)
            counts.received += 1
    finally:
        counts.accepted = counts.replied = counts.received
        session.close()  # type: ignore[no-untyped-call]  # untyped in stub


def _echo_link(port: int, session_id: str, counts: _EchoCounts) -> None:
    """Answer every accepted command with a feedback message, as a slave would, at once."""
    config = ZenohConfig("peer", (_endpoint(port),), (), subscriber_channel="fifo")
    with ZenohTransport(config) as transport:
        endpoint = LinkEndpoint(
            transport,
            session_id,
            "slave",
            Impairment(ImpairmentConfig(), np.random.default_rng(0)),
            congestion="block",
        )
        subscription = _blocking(endpoint.subscription)
        receiver = LinkReceiver.for_commands(ReceiverConfig(session_id=session_id))
        print(_READY, flush=True)
        try:
            transport.wait_matched(endpoint.out_key, START_TIMEOUT_S)
            print(_MATCHED, flush=True)
            wall_clock = time.time_ns
            monotonic = time.monotonic
            recv = subscription.recv_blocking
            seq = SEQ_START
            while True:
                command = receiver.receive(recv(), wall_time_ns=wall_clock())
                if command is None:
                    continue  # counted by the receiver; the master will time out
                # Positional, in field order, as the slave builds it (keywords would cost
                # as much as the tuple itself).
                feedback = FeedbackMsg(
                    SCHEMA_VERSION,
                    session_id,
                    seq,
                    command.sender_tick,
                    command.sender_time_s,
                    wall_clock(),  # sender_wall_time_ns
                    0.0,  # force_n
                    command.position_m,
                    command.velocity_m_s,
                    0.0,  # drawer_position_m
                    command.energy_in_j,
                    command.energy_out_j,
                    0,  # flags
                )
                seq += 1
                now_s = monotonic()
                endpoint.send(encode(feedback), now_s)
                endpoint.tick(now_s)
        finally:
            stats = receiver.stats()
            counts.received = stats.received
            counts.accepted = stats.accepted
            counts.rejected = stats.rejected_total
            counts.replied = endpoint.published


def _raise_stop(signum: int, frame: FrameType | None) -> None:
    """SIGTERM handler of the echo child: unwind the echo loop (even out of a blocked recv)."""
    raise _StopRequested(signal.Signals(signum).name)


def _signal_stop_at_end_of_stdin() -> None:
    """Read stdin to its end (the parent closes it), then send ourselves SIGTERM.

    Reads the file descriptor, not ``sys.stdin.buffer``: a daemon thread still blocked inside
    the buffered reader when the interpreter exits holds its lock and aborts the shutdown.
    """
    fd = sys.stdin.fileno()
    while os.read(fd, _STDIN_CHUNK_BYTES):
        pass
    os.kill(os.getpid(), signal.SIGTERM)


def _run_echo(role: EchoRole, port: int, session_id: str) -> int:
    """Run an echo child until SIGTERM or the end of stdin; print its counts; exit code."""
    counts = _EchoCounts()
    signal.signal(signal.SIGTERM, _raise_stop)
    threading.Thread(target=_signal_stop_at_end_of_stdin, name="stdin-eof", daemon=True).start()
    try:
        if role == "echo-raw":
            _echo_raw(port, session_id, counts)
        else:
            _echo_link(port, session_id, counts)
    except _StopRequested as stop:
        _LOG.info("%s: stopping on %s", role, stop)
    finally:
        # The session is closed by now; a second stop request must not cut this line.
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        print(
            f"{_DONE} received={counts.received} accepted={counts.accepted} "
            f"rejected={counts.rejected} replied={counts.replied}",
            flush=True,
        )
    return 0


def _print_bench(result: dict[str, float]) -> None:
    for key in sorted(result):
        print(f"{key}: {result[key]:.3f}")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the entry point: the two echo roles and ``bench``."""
    parser = argparse.ArgumentParser(prog=f"python -m {_MODULE}", description=__doc__)
    parser.add_argument("-v", "--verbose", action="store_true", help="log at INFO level")
    sub = parser.add_subparsers(dest="command", required=True)
    for role in ECHO_ROLES:
        echo = sub.add_parser(role, help=f"child process: {role} (started by the benchmark)")
        echo.add_argument("--port", type=int, required=True, help="TCP port to listen on")
        echo.add_argument("--session-id", default=SESSION_ID)
    bench = sub.add_parser("bench", help="measure and print the link and raw Zenoh RTTs")
    bench.add_argument("--n-samples", type=int, default=2000)
    bench.add_argument("--warmup", type=int, default=200)
    bench.add_argument("--blocks", type=int, default=DEFAULT_BLOCKS)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run an echo child or the benchmark; exit non-zero with one clear line on a project error.

    Args:
        argv: the arguments (default ``sys.argv[1:]``).

    Returns:
        The exit code.
    """
    args = build_parser().parse_args(argv)
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    try:
        if args.command == "bench":
            _print_bench(run_rtt_bench(args.n_samples, args.warmup, n_blocks=args.blocks))
            return 0
        return _run_echo(args.command, args.port, args.session_id)
    except TelerehabError as exc:
        print(f"link_rtt: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
