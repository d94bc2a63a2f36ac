"""The parent side of the RTT benchmark: time ping-pongs against an echo child, raw or link."""

import socket
import time

import numpy as np
import zenoh
from numpy.typing import NDArray

from telerehab.bench.echo_child import REPLY_TIMEOUT_S, EchoChild, Watchdog, interrupted
from telerehab.bench.rtt_protocol import (
    EXIT_TIMEOUT_S,
    LOOPBACK_HOST,
    MATCHED,
    MAX_PORT,
    PING_INDEX_BYTES,
    READY,
    SEQ_START,
    SESSION_ID,
    START_TIMEOUT_S,
    bare_zenoh_config,
    bench_command,
    blocking,
    declare_raw_publisher,
    loopback_endpoint,
    wait_matched,
)
from telerehab.bench.rtt_stats import PingPongRun, RttStats
from telerehab.errors import ConfigError, TransportError
from telerehab.link.codec import encode
from telerehab.link.endpoint import LinkEndpoint
from telerehab.link.impairment import Impairment, ImpairmentConfig
from telerehab.link.keys import command_key, feedback_key
from telerehab.link.messages import (
    MAX_MESSAGE_BYTES,
    FeedbackMsg,
)
from telerehab.link.receiver import LinkReceiver, ReceiverConfig
from telerehab.link.transport import DEFAULT_SUBSCRIPTION_CAPACITY
from telerehab.link.zenoh_transport import ZenohConfig, ZenohSubscription, ZenohTransport


def pick_port(port_base: int | None) -> int:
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


def check_counts(n_samples: int, warmup: int) -> None:
    """Refuse a non-positive ``n_samples`` or a negative ``warmup`` with a ConfigError."""
    if type(n_samples) is not int or n_samples < 1:
        raise ConfigError(f"n_samples={n_samples!r} is invalid; allowed: an integer >= 1")
    if type(warmup) is not int or warmup < 0:
        raise ConfigError(f"warmup={warmup!r} is invalid; allowed: an integer >= 0")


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
    check_counts(n_samples, warmup)
    if type(payload_bytes) is not int or not PING_INDEX_BYTES <= payload_bytes <= MAX_MESSAGE_BYTES:
        raise ConfigError(
            f"payload_bytes={payload_bytes!r} is invalid; allowed: an integer in "
            f"[{PING_INDEX_BYTES}, {MAX_MESSAGE_BYTES}]"
        )
    padding = bytes(payload_bytes - PING_INDEX_BYTES)
    pings = [i.to_bytes(PING_INDEX_BYTES, "little") + padding for i in range(warmup + n_samples)]
    port = pick_port(port_base)
    child = EchoChild("echo-raw", port, session_id)
    try:
        child.expect(READY, START_TIMEOUT_S)
        session = zenoh.open(bare_zenoh_config((), (loopback_endpoint(port),)))
        try:
            ping_key = command_key(session_id)
            publisher = declare_raw_publisher(session, ping_key)
            subscriber = session.declare_subscriber(
                feedback_key(session_id), zenoh.handlers.FifoChannel(DEFAULT_SUBSCRIPTION_CAPACITY)
            )
            wait_matched(publisher, ping_key, START_TIMEOUT_S)
            child.expect(MATCHED, START_TIMEOUT_S)
            with Watchdog(child, session.close, REPLY_TIMEOUT_S) as watchdog:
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
    watchdog: Watchdog,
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
        raise interrupted(watchdog, exc) from exc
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
    check_counts(n_samples, warmup)
    port = pick_port(port_base)
    child = EchoChild("echo-link", port, session_id)
    try:
        child.expect(READY, START_TIMEOUT_S)
        config = ZenohConfig("peer", (), (loopback_endpoint(port),), subscriber_channel="fifo")
        with ZenohTransport(config) as transport:
            endpoint = LinkEndpoint(
                transport,
                session_id,
                "master",
                Impairment(ImpairmentConfig(), np.random.default_rng(0)),
                congestion="block",
            )
            subscription = blocking(endpoint.subscription)
            receiver = LinkReceiver.for_feedback(ReceiverConfig(session_id=session_id))
            transport.wait_matched(endpoint.out_key, START_TIMEOUT_S)
            child.expect(MATCHED, START_TIMEOUT_S)
            with Watchdog(child, transport.interrupt, REPLY_TIMEOUT_S) as watchdog:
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


def _link_ping_loop(
    endpoint: LinkEndpoint,
    subscription: ZenohSubscription,
    receiver: LinkReceiver[FeedbackMsg],
    session_id: str,
    n_total: int,
    warmup: int,
    watchdog: Watchdog,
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
            command = bench_command(seq, session_id)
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
        raise interrupted(watchdog, exc) from exc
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
