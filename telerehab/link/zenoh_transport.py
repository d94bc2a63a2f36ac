"""The Zenoh 1.10 transport: one session, one publisher per key, subscribers polled or waited on."""

import json
import logging
import math
import re
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Final, Literal

import zenoh

from telerehab.errors import ConfigError, LinkTimeoutError, TransportError
from telerehab.link.transport import (
    DEFAULT_SUBSCRIPTION_CAPACITY,
    WAIT_POLL_S,
    Congestion,
    Subscription,
    Transport,
    advertise_once,
    poll_until_deadline,
)
from telerehab.link.zenoh_security import SECURE_PROTOCOL, ZenohSecurity
from telerehab.validation import bounded, check_fields, check_number

_LOG = logging.getLogger(__name__)

WAIT_SPIN_S: Final = 0.002
"""How long :meth:`ZenohSubscription.wait` spins (yielding) before it polls with sleeps [s]."""
WATCHDOG_PERIOD_S: Final = 0.05
"""How often the watchdog of :meth:`ZenohSubscription.wait_next` checks its deadline [s]."""

ZenohMode = Literal["peer", "client"]
"""``peer``: talks directly to the peers it connects to or that connect to it; ``client``:
talks only through the router or peer it connects to."""
SubscriberChannel = Literal["ring", "fifo"]
"""``ring``: a full channel drops its oldest sample (never stalls Zenoh's threads); ``fifo``: a
full channel blocks Zenoh's receive thread until the caller drains it (nothing is lost)."""

ZENOH_MODES: Final[tuple[ZenohMode, ...]] = ("peer", "client")
SUBSCRIBER_CHANNELS: Final[tuple[SubscriberChannel, ...]] = ("ring", "fifo")
_ENDPOINT_RE: Final = re.compile(r"[a-z][a-z0-9+-]*/\S+")
_CONGESTION_CONTROLS: Final = {
    "drop": zenoh.CongestionControl.DROP,
    "block": zenoh.CongestionControl.BLOCK,
}


@dataclass(frozen=True, slots=True)
class ZenohConfig:
    """How one process joins the Zenoh network.

    The fields below always override the same keys of ``config_file``; the file supplies
    everything else (TLS, user/password, access control, ...). ``listen/endpoints`` is always
    written, even empty, because an unset list makes a peer listen on all interfaces.

    Attributes:
        mode: ``"peer"`` or ``"client"``.
        listen_endpoints: endpoints to listen on, e.g. ``("tcp/127.0.0.1:7447",)``; a client
            listens on none.
        connect_endpoints: endpoints to connect to, e.g. ``("tcp/10.0.0.2:7447",)``; a client
            needs at least one unless ``multicast_scouting`` is on.
        multicast_scouting: discover peers by UDP multicast (off: only the endpoints above).
        config_file: a Zenoh JSON5 config file to start from, or None.
        subscriber_channel: ``"ring"`` or ``"fifo"`` (see :data:`SubscriberChannel`).
        subscription_capacity: samples each subscriber's channel holds.
        express: publish without batching (lower latency at high rate, more packets).
        low_latency: Zenoh's low-latency unicast transport (``transport/unicast/lowlatency``,
            with ``qos`` off as it requires): a sample is written to the link by the
            publishing thread instead of a transmit task, and read without QoS queues. Both
            peers must ask for it, or they fall back to the usual transport. It has no QoS
            priorities (this link uses none) and no fragmentation (the link's messages are a
            few hundred bytes). Off: the file (or Zenoh's default) decides.
        security: mutual TLS and access control, or None (the link is as the file makes it).
            With it, every endpoint must be ``tls/...`` and multicast scouting off: a secure
            session never opens a plain link.
    """

    mode: ZenohMode
    listen_endpoints: tuple[str, ...]
    connect_endpoints: tuple[str, ...]
    multicast_scouting: bool = False
    config_file: str | None = None
    subscriber_channel: SubscriberChannel = "ring"
    subscription_capacity: int = bounded(DEFAULT_SUBSCRIPTION_CAPACITY, ge=1, le=10**7)
    express: bool = True
    low_latency: bool = False
    security: ZenohSecurity | None = None

    def __post_init__(self) -> None:
        """Validate every field.

        Raises:
            ConfigError: naming the field, its value and what is allowed.
        """
        check_fields(self)
        for name in ("listen_endpoints", "connect_endpoints"):
            for endpoint in getattr(self, name):
                if not _ENDPOINT_RE.fullmatch(endpoint):
                    raise ConfigError(
                        f"{name} = {endpoint!r}: must be '<protocol>/<address>', "
                        "e.g. 'tcp/127.0.0.1:7447'"
                    )
        if self.config_file is not None and not self.config_file:
            raise ConfigError(
                "config_file = '': must be a path or None"
            )
        if self.security is not None:
            self._check_secure()
        if self.mode == "client":
            if self.listen_endpoints:
                raise ConfigError(
                    f"listen_endpoints = {self.listen_endpoints!r}: with mode = 'client' must "
                    "be () (a client does not listen)"
                )
            if not self.connect_endpoints and not self.multicast_scouting:
                raise ConfigError(
                    "connect_endpoints = (): with mode = 'client' and no multicast scouting "
                    "must hold at least one endpoint to connect to"
                )


    def _check_secure(self) -> None:
        """Refuse what would let a secure session open or offer a plain link."""
        for name in ("listen_endpoints", "connect_endpoints"):
            for endpoint in getattr(self, name):
                if not endpoint.startswith(f"{SECURE_PROTOCOL}/"):
                    raise ConfigError(
                        f"{name} = {endpoint!r}: with security on must be "
                        f"'{SECURE_PROTOCOL}/<address>' (never a plain link)"
                    )
        if self.multicast_scouting:
            raise ConfigError(
                "multicast_scouting = True: with security on must be False (peers are named "
                "by their endpoints, never discovered)"
            )


def build_zenoh_config(config: ZenohConfig) -> zenoh.Config:
    """Turn a :class:`ZenohConfig` into a ``zenoh.Config``.

    Args:
        config: the validated configuration.

    Returns:
        The Zenoh configuration, with ``mode``, ``listen/endpoints``, ``connect/endpoints``
        and ``scouting/multicast/enabled`` set explicitly, and with ``security``, the TLS
        keys, ``transport/link/protocols = ["tls"]`` and ``access_control`` (written last: the
        config file cannot override them).

    Raises:
        ConfigError: if the config file cannot be read or Zenoh refuses a value.
    """
    if config.config_file is None:
        zenoh_config = zenoh.Config()
    else:
        try:
            zenoh_config = zenoh.Config.from_file(config.config_file)
        except zenoh.ZError as exc:
            raise ConfigError(
                f"ZenohConfig.config_file={config.config_file!r} cannot be loaded: {exc}"
            ) from exc
    settings: list[tuple[str, object]] = [
        ("mode", config.mode),
        ("listen/endpoints", list(config.listen_endpoints)),
        ("connect/endpoints", list(config.connect_endpoints)),
        ("scouting/multicast/enabled", config.multicast_scouting),
    ]
    if config.low_latency:
        settings += [
            ("transport/unicast/lowlatency", True),
            ("transport/unicast/qos/enabled", False),
        ]
    for key, value in settings:
        try:
            zenoh_config.insert_json5(key, json.dumps(value))
        except zenoh.ZError as exc:
            raise ConfigError(f"Zenoh refuses {key}={value!r}: {exc}") from exc
    if config.security is not None:
        for key, text in config.security.settings():
            try:
                zenoh_config.insert_json5(key, text)
            except zenoh.ZError as exc:
                raise ConfigError(f"Zenoh refuses {key}={text}: {exc}") from exc
    return zenoh_config


def _is_matched(publisher: zenoh.Publisher) -> bool:
    """Whether a subscriber matches ``publisher``.

    zenoh 1.10's stub types ``Publisher.matching_status`` as ``bool`` but it returns a
    ``MatchingStatus`` (always truthy) whose ``matching`` attribute is the answer.
    """
    status: object = publisher.matching_status
    return bool(getattr(status, "matching", status))


class ZenohSubscription(Subscription):
    """A Zenoh subscriber with a ring or FIFO channel, drained by the caller's loop.

    No callback runs user code on Zenoh's threads: samples wait in the channel until
    :meth:`drain` takes them, or :meth:`recv_blocking` sleeps until the next one arrives.
    """

    def __init__(
        self,
        subscriber: "zenoh.Subscriber[zenoh.Handler[zenoh.Sample]]",
        key: str,
        capacity: int,
        interrupt: Callable[[], None] | None = None,
    ) -> None:
        """Wrap a declared subscriber; use :meth:`ZenohTransport.subscribe` instead.

        Args:
            subscriber: the declared Zenoh subscriber with a channel handler.
            key: its key expression.
            capacity: its channel's capacity (bounds one :meth:`drain`).
            interrupt: what wakes a blocked receive (the transport's
                :meth:`ZenohTransport.interrupt`); without it :meth:`wait_next` polls.
        """
        self._subscriber = subscriber
        self._key = key
        self._capacity = capacity
        self._closed = False
        self._interrupt = interrupt
        self._deadline_s = math.inf  # of the blocked wait_next (monotonic), inf when none
        self._timed_out = False
        self._watchdog: threading.Thread | None = None

    def drain(self) -> list[bytes]:
        """See :meth:`Subscription.drain`; takes at most ``capacity`` samples per call."""
        payloads: list[bytes] = []
        if self._closed:
            return payloads
        try_recv = self._subscriber.try_recv
        for _ in range(self._capacity):
            sample = try_recv()
            if sample is None:
                break
            payloads.append(sample.payload.to_bytes())
        return payloads

    def wait(self, timeout_s: float) -> list[bytes]:
        """See :meth:`Subscription.wait`.

        Spins on the channel, yielding the CPU between tries, for up to ``WAIT_SPIN_S`` (a
        sample from a nearby peer usually arrives within it; a sleep would add wake-up
        latency), then polls every ``WAIT_POLL_S``.
        """
        check_number("Subscription.wait.timeout_s", timeout_s, ge=0.0, le=1e9)
        start = time.monotonic()
        spin_until = start + min(WAIT_SPIN_S, timeout_s)
        try_recv = self._subscriber.try_recv
        while not self._closed:
            sample = try_recv()
            if sample is not None:
                return [sample.payload.to_bytes(), *self.drain()]
            if time.monotonic() >= spin_until:
                break
            time.sleep(0)
        remaining = timeout_s - (time.monotonic() - start)
        return poll_until_deadline(self, max(remaining, 0.0), self._key)

    def wait_next(self, timeout_s: float) -> list[bytes]:
        """See :meth:`Subscription.wait_next`: asleep in Zenoh's channel, woken by the sample.

        Blocks in the channel's receive, which takes no CPU from Zenoh's threads and wakes as
        soon as the sample is queued (why not poll first: docs/design.md, "Lockstep over
        Zenoh"). A watchdog
        thread (started on first use, checking every ``WATCHDOG_PERIOD_S``) ends a wait that
        outlasts ``timeout_s`` by interrupting the transport: after a timeout it is closed.

        Raises:
            LinkTimeoutError: nothing arrived within ``timeout_s`` (the transport is closed).
            TransportError: the transport was interrupted or closed otherwise.
        """
        if self._interrupt is None:
            return self.wait(timeout_s)
        check_number("Subscription.wait_next.timeout_s", timeout_s, ge=0.0, le=1e9)
        if self._timed_out:
            raise LinkTimeoutError(
                f"nothing received on {self._key!r} before an earlier timeout "
                "(the transport is closed)"
            )
        if self._closed:
            raise TransportError(f"the subscription to {self._key!r} is closed")
        if self._watchdog is None:
            self._watchdog = threading.Thread(
                target=self._watch, name=f"wait-watchdog {self._key}", daemon=True
            )
            self._watchdog.start()
        self._deadline_s = time.monotonic() + timeout_s
        try:
            sample = self._subscriber.recv()
        except zenoh.ZError as exc:
            if self._timed_out:
                raise LinkTimeoutError(
                    f"nothing received on {self._key!r} within timeout_s={timeout_s} "
                    "(the transport is closed)"
                ) from exc
            raise TransportError(f"receiving on {self._key!r} stopped: {exc}") from exc
        finally:
            self._deadline_s = math.inf
        # The one that woke it: a lockstep loop needs no more, and takes the rest at its next
        # drain (each further try_recv here would cost a call on the loop's critical path).
        return [sample.payload.to_bytes()]

    def _watch(self) -> None:
        """The watchdog of :meth:`wait_next`: interrupts the transport past the deadline."""
        while not self._closed:
            time.sleep(WATCHDOG_PERIOD_S)
            if time.monotonic() > self._deadline_s and self._interrupt is not None:
                self._timed_out = True
                _LOG.warning("no sample on %s before the deadline: interrupting", self._key)
                self._interrupt()
                return

    def recv_blocking(self) -> bytes:
        """Block until one payload arrives and take it, sleeping in the channel (no polling).

        For a loop with nothing to do until the next message (an echo, a ping-pong): the
        thread is woken by Zenoh as soon as a sample is queued, where :meth:`wait` spins, then
        polls. Zenoh's channel has no timed receive, so there is no timeout: to wake a blocked
        call from another thread, use :meth:`ZenohTransport.interrupt` (:meth:`close` cannot:
        Zenoh refuses to undeclare a subscriber that a thread is waiting on). Call it from one
        thread at a time.

        Returns:
            The payload.

        Raises:
            TransportError: if the subscription is closed, or its transport was interrupted or
                closed, before or during the wait.
        """
        if self._closed:
            raise TransportError(f"the subscription to {self._key!r} is closed")
        try:
            sample = self._subscriber.recv()
        except zenoh.ZError as exc:
            raise TransportError(f"receiving on {self._key!r} stopped: {exc}") from exc
        return sample.payload.to_bytes()

    def close(self) -> None:
        """See :meth:`Subscription.close`."""
        if not self._closed:
            self._closed = True
            self._subscriber.undeclare()  # type: ignore[no-untyped-call]  # untyped in stub
            if self._watchdog is not None and self._watchdog is not threading.current_thread():
                # Joined, not left to interpreter exit: a daemon thread still alive then is
                # ended inside the runtime's finalisation, which can abort the process.
                self._watchdog.join(timeout=2 * WATCHDOG_PERIOD_S)


class ZenohTransport(Transport):
    """A :class:`Transport` over one Zenoh session.

    Open sessions after starting child processes, or start them with ``spawn``: a session
    inherited through ``fork()`` is dead. Always close (or use ``with``): an unclosed session
    can hang interpreter exit.
    """

    def __init__(self, config: ZenohConfig) -> None:
        """Open the Zenoh session.

        Args:
            config: how to join the network.

        Raises:
            ConfigError: if Zenoh refuses the configuration.
            TransportError: if the session cannot be opened (endpoint busy, no router, ...).
        """
        self._config = config
        zenoh_config = build_zenoh_config(config)
        try:
            self._session = zenoh.open(zenoh_config)
        except zenoh.ZError as exc:
            raise TransportError(
                f"cannot open a Zenoh session (mode={config.mode!r}, "
                f"listen={config.listen_endpoints!r}, connect={config.connect_endpoints!r}): "
                f"{exc}"
            ) from exc
        self._advertised: dict[str, Congestion] = {}
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._subscriptions: list[ZenohSubscription] = []
        self._closed = False
        _LOG.info(
            "zenoh session open: mode=%s listen=%s connect=%s link=%s",
            config.mode,
            config.listen_endpoints,
            config.connect_endpoints,
            "mutual TLS + access control" if config.security else "as configured",
        )

    @property
    def config(self) -> ZenohConfig:
        """The configuration this transport was opened with."""
        return self._config

    def advertise(self, key: str, congestion: Congestion = "drop") -> None:
        """See :meth:`Transport.advertise`; declares the Zenoh publisher."""
        self._check_open()
        if advertise_once(self._advertised, key, congestion):
            try:
                self._publishers[key] = self._session.declare_publisher(
                    key,
                    congestion_control=_CONGESTION_CONTROLS[congestion],
                    express=self._config.express,
                )
            except zenoh.ZError as exc:
                del self._advertised[key]
                raise TransportError(f"cannot declare a publisher on {key!r}: {exc}") from exc

    def publish(self, key: str, payload: bytes) -> None:
        """See :meth:`Transport.publish`."""
        publisher = self._publishers.get(key)
        if publisher is None:
            self.advertise(key)
            publisher = self._publishers[key]
        try:
            publisher.put(payload)
        except zenoh.ZError as exc:
            raise TransportError(f"cannot publish on {key!r}: {exc}") from exc

    def subscribe(self, key: str) -> ZenohSubscription:
        """See :meth:`Transport.subscribe`."""
        self._check_open()
        capacity = self._config.subscription_capacity
        handler: (
            zenoh.handlers.RingChannel[zenoh.Sample] | zenoh.handlers.FifoChannel[zenoh.Sample]
        ) = (
            zenoh.handlers.RingChannel(capacity)
            if self._config.subscriber_channel == "ring"
            else zenoh.handlers.FifoChannel(capacity)
        )
        try:
            subscriber = self._session.declare_subscriber(key, handler)
        except zenoh.ZError as exc:
            raise TransportError(f"cannot declare a subscriber on {key!r}: {exc}") from exc
        subscription = ZenohSubscription(subscriber, key, capacity, self.interrupt)
        self._subscriptions.append(subscription)
        return subscription

    def wait_matched(self, key: str, timeout_s: float) -> None:
        """Block until some subscriber matches the publisher of ``key`` (a start-up handshake).

        Args:
            key: an advertised key (advertised with ``"drop"`` if not yet).
            timeout_s: longest time to wait [s].

        Raises:
            LinkTimeoutError: if no subscriber matched within ``timeout_s``.
            TransportError: if the transport is closed.
        """
        check_number("ZenohTransport.wait_matched.timeout_s", timeout_s, ge=0.0, le=1e9)
        if key not in self._publishers:
            self.advertise(key)
        publisher = self._publishers[key]
        deadline_s = time.monotonic() + timeout_s
        while not _is_matched(publisher):
            remaining_s = deadline_s - time.monotonic()
            if remaining_s <= 0.0:
                raise LinkTimeoutError(
                    f"no subscriber matched {key!r} within timeout_s={timeout_s}"
                )
            time.sleep(min(WAIT_POLL_S * 10, remaining_s))

    def interrupt(self) -> None:
        """Close the Zenoh session from any thread, waking every blocked receive at once.

        A :meth:`ZenohSubscription.recv_blocking` waiting now, or called later, raises
        ``TransportError``; so does :meth:`publish`. The thread that owns the transport must
        still call :meth:`close`. Idempotent.
        """
        self._session.close()  # type: ignore[no-untyped-call]  # untyped in stub

    def close(self) -> None:
        """See :meth:`Transport.close`: undeclares everything, then closes the session."""
        if self._closed:
            return
        self._closed = True
        for subscription in self._subscriptions:
            subscription.close()
        for publisher in self._publishers.values():
            publisher.undeclare()  # type: ignore[no-untyped-call]  # untyped in stub
        self._subscriptions.clear()
        self._publishers.clear()
        self._session.close()  # type: ignore[no-untyped-call]  # untyped in stub
        _LOG.info("zenoh session closed")

    def _check_open(self) -> None:
        if self._closed:
            raise TransportError("ZenohTransport is closed")


def free_loopback_port() -> int:
    """A TCP port free on 127.0.0.1 now, for a loopback endpoint ``tcp/127.0.0.1:<port>``."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        port: int = sock.getsockname()[1]
        return port
