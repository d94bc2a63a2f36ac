"""The echo child of the RTT benchmark: republish raw bytes, or answer commands as a slave would.

Run as ``python -m telerehab.bench.link_rtt echo-raw|echo-link``; it prints ``ready``,
``matched`` and, when stopped (SIGTERM or the end of stdin), ``done`` with its counts.
"""

import logging
import os
import signal
import sys
import threading
import time
from types import FrameType
from typing import Final

import numpy as np
import zenoh

from telerehab.bench.rtt_protocol import (
    DONE,
    MATCHED,
    READY,
    SEQ_START,
    START_TIMEOUT_S,
    EchoCounts,
    EchoRole,
    bare_zenoh_config,
    blocking,
    declare_raw_publisher,
    loopback_endpoint,
    wait_matched,
)
from telerehab.link.codec import encode
from telerehab.link.endpoint import LinkEndpoint
from telerehab.link.impairment import Impairment, ImpairmentConfig
from telerehab.link.keys import command_key, feedback_key
from telerehab.link.messages import (
    SCHEMA_VERSION,
    FeedbackMsg,
)
from telerehab.link.receiver import LinkReceiver, ReceiverConfig
from telerehab.link.transport import DEFAULT_SUBSCRIPTION_CAPACITY
from telerehab.link.zenoh_transport import ZenohConfig, ZenohTransport

_LOG = logging.getLogger(__name__)

_STDIN_CHUNK_BYTES: Final = 4096


class _StopRequested(Exception):
    """SIGTERM, or the end of stdin: the parent wants the echo child to stop."""


def _echo_raw(port: int, session_id: str, counts: EchoCounts) -> None:
    """Republish every payload received on the command key, unchanged, on the feedback key."""
    session = zenoh.open(bare_zenoh_config((loopback_endpoint(port),), ()))
    try:
        subscriber = session.declare_subscriber(
            command_key(session_id), zenoh.handlers.FifoChannel(DEFAULT_SUBSCRIPTION_CAPACITY)
        )
        reply_key = feedback_key(session_id)
        publisher = declare_raw_publisher(session, reply_key)
        print(READY, flush=True)
        wait_matched(publisher, reply_key, START_TIMEOUT_S)
        print(MATCHED, flush=True)
        recv = subscriber.recv
        put = publisher.put
        while True:
            put(recv().payload)
            counts.received += 1
    finally:
        counts.accepted = counts.replied = counts.received
        session.close()  # type: ignore[no-untyped-call]  # untyped in stub


def _echo_link(port: int, session_id: str, counts: EchoCounts) -> None:
    """Answer every accepted command with a feedback message, as a slave would, at once."""
    config = ZenohConfig("peer", (loopback_endpoint(port),), (), subscriber_channel="fifo")
    with ZenohTransport(config) as transport:
        endpoint = LinkEndpoint(
            transport,
            session_id,
            "slave",
            Impairment(ImpairmentConfig(), np.random.default_rng(0)),
            congestion="block",
        )
        subscription = blocking(endpoint.subscription)
        receiver = LinkReceiver.for_commands(ReceiverConfig(session_id=session_id))
        print(READY, flush=True)
        try:
            transport.wait_matched(endpoint.out_key, START_TIMEOUT_S)
            print(MATCHED, flush=True)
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


def run_echo(role: EchoRole, port: int, session_id: str) -> int:
    """Run an echo child until SIGTERM or the end of stdin; print its counts; exit code."""
    counts = EchoCounts()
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
            f"{DONE} received={counts.received} accepted={counts.accepted} "
            f"rejected={counts.rejected} replied={counts.replied}",
            flush=True,
        )
    return 0
