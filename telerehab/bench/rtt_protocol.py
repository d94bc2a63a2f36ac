"""What both processes of the RTT benchmark share: constants, the stdout protocol, Zenoh helpers.

The parent (:mod:`telerehab.bench.ping_pong`) and the echo child
(:mod:`telerehab.bench.echo_server`) must agree on ports, keys, message lengths and the words
the child prints (``ready``, ``matched``, ``done ...``), so those live here.
"""

import json
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Final, Literal

import zenoh

from telerehab.errors import LinkTimeoutError, TransportError
from telerehab.link.codec import encode
from telerehab.link.messages import (
    SCHEMA_VERSION,
    CommandFlags,
    CommandMsg,
)
from telerehab.link.transport import Subscription
from telerehab.link.zenoh_transport import ZenohSubscription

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
EXIT_TIMEOUT_S: Final = 5.0
"""Longest wait for the child to exit after its stdin is closed, then after SIGTERM [s]."""
MAX_PORT: Final = 65535

ECHO_MODULE: Final = "telerehab.bench.link_rtt"
READY: Final = "ready"
MATCHED: Final = "matched"
DONE: Final = "done"
_MATCH_POLL_S: Final = 0.002


@dataclass(slots=True)
class EchoCounts:
    """What an echo child counted; printed on its ``done`` line."""

    received: int = 0
    accepted: int = 0
    rejected: int = 0
    replied: int = 0


def loopback_endpoint(port: int) -> str:
    """The Zenoh endpoint ``tcp/127.0.0.1:<port>``."""
    return f"tcp/{LOOPBACK_HOST}:{port}"


def bare_zenoh_config(listen: Sequence[str], connect: Sequence[str]) -> zenoh.Config:
    """A plain Zenoh peer config with the same network keys the link's config sets."""
    config = zenoh.Config()
    config.insert_json5("mode", json.dumps("peer"))
    config.insert_json5("listen/endpoints", json.dumps(list(listen)))
    config.insert_json5("connect/endpoints", json.dumps(list(connect)))
    config.insert_json5("scouting/multicast/enabled", json.dumps(False))
    return config


def declare_raw_publisher(session: zenoh.Session, key: str) -> zenoh.Publisher:
    """A publisher with the settings of the link's: BLOCK congestion control, express."""
    return session.declare_publisher(
        key, congestion_control=zenoh.CongestionControl.BLOCK, express=True
    )


def wait_matched(publisher: zenoh.Publisher, key: str, timeout_s: float) -> None:
    """Block until a subscriber matches ``publisher``; see ``ZenohTransport.wait_matched``."""
    deadline_s = time.monotonic() + timeout_s
    # The stub types matching_status as bool; it is a MatchingStatus with a .matching bool.
    while not getattr(publisher.matching_status, "matching", False):
        if time.monotonic() >= deadline_s:
            raise LinkTimeoutError(f"no subscriber matched {key!r} within timeout_s={timeout_s}")
        time.sleep(_MATCH_POLL_S)


def blocking(subscription: Subscription) -> ZenohSubscription:
    """The subscription as a :class:`ZenohSubscription`, the kind with a blocking receive."""
    if not isinstance(subscription, ZenohSubscription):
        raise TransportError(f"expected a ZenohSubscription, got {type(subscription)}")
    return subscription


def bench_command(seq: int, session_id: str) -> CommandMsg:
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
    return len(encode(bench_command(SEQ_START, session_id)))
