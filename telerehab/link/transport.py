"""The transport interface (publish bytes on a key, drain subscriptions) and its in-memory fake."""

import abc
import threading
import time
from collections import deque
from types import TracebackType
from typing import Final, Literal, Self

from telerehab.errors import ConfigError, LinkTimeoutError, TransportError
from telerehab.validation import check_choice, check_number

Congestion = Literal["drop", "block"]
"""What a publisher does when the network queue is full: drop the message or wait.

``drop`` suits high-rate state streams (the next message supersedes the lost one); ``block``
suits what must not be lost.
"""
CONGESTIONS: Final[tuple[Congestion, ...]] = ("drop", "block")
DEFAULT_SUBSCRIPTION_CAPACITY: Final = 4096
"""Default number of payloads a subscription holds before it drops the oldest."""
WAIT_POLL_S: Final = 0.0002
"""Polling period of :meth:`Subscription.wait` where the backend offers no timed wait [s]."""


class Subscription(abc.ABC):
    """Payloads received on one key, taken by the caller's loop without blocking."""

    @abc.abstractmethod
    def drain(self) -> list[bytes]:
        """Take every payload received since the last call, oldest first; never blocks.

        Returns:
            The payloads; empty if none arrived.
        """

    @abc.abstractmethod
    def wait(self, timeout_s: float) -> list[bytes]:
        """Block until at least one payload is there, then take them all.

        Meant for start-up and tests, not for a control loop.

        Args:
            timeout_s: longest time to wait [s].

        Returns:
            The payloads, at least one.

        Raises:
            LinkTimeoutError: if nothing arrived within ``timeout_s``.
        """

    def wait_next(self, timeout_s: float) -> list[bytes]:
        """Block until at least one payload is there, then take it or more (a loop's idle wait).

        For a loop that has nothing else to do until the peer's next message (lockstep). A
        transport may wait here with less latency than :meth:`wait` (e.g. asleep in the
        backend's channel instead of polling), at the price that running out of ``timeout_s``
        may leave it unusable (the peer is taken as gone); it may leave further payloads for
        the next :meth:`drain`. The default is :meth:`wait`.

        Args:
            timeout_s: longest time to wait [s].

        Returns:
            The payloads, at least one.

        Raises:
            LinkTimeoutError: if nothing arrived within ``timeout_s``.
        """
        return self.wait(timeout_s)

    @abc.abstractmethod
    def close(self) -> None:
        """Stop receiving; idempotent."""


class Transport(abc.ABC):
    """Moves opaque payloads between processes by key expression (see ``keys.py``).

    Usable as a context manager that closes it on exit.
    """

    @abc.abstractmethod
    def advertise(self, key: str, congestion: Congestion = "drop") -> None:
        """Declare the publisher of ``key`` once, with its congestion control.

        Publishing on a key never advertised advertises it with ``"drop"``.

        Args:
            key: the key expression published on.
            congestion: what to do when the network queue is full.

        Raises:
            ConfigError: if ``key`` was already advertised with another congestion control.
            TransportError: if the transport is closed.
        """

    @abc.abstractmethod
    def publish(self, key: str, payload: bytes) -> None:
        """Send one payload to every subscriber of ``key``.

        Args:
            key: the key expression.
            payload: the bytes to send.

        Raises:
            TransportError: if the transport is closed.
        """

    @abc.abstractmethod
    def subscribe(self, key: str) -> Subscription:
        """Start receiving payloads published on ``key``.

        Args:
            key: the key expression.

        Returns:
            The subscription; it is closed with the transport.

        Raises:
            TransportError: if the transport is closed.
        """

    @abc.abstractmethod
    def close(self) -> None:
        """Close every subscription and publisher, then the transport; idempotent."""

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.close()


class InMemoryHub:
    """The shared medium of :class:`InMemoryTransport`: every transport on one hub sees the others.

    Keys match exactly (no wildcards). Thread-safe.
    """

    def __init__(self) -> None:
        """Create an empty hub."""
        self._lock = threading.Lock()
        # Per key an immutable tuple, replaced whole under the lock: a publisher reads it
        # without locking (one dict lookup is atomic) and never sees a half-updated list.
        self._subscriptions: dict[str, tuple[InMemorySubscription, ...]] = {}

    def _attach(self, key: str, subscription: "InMemorySubscription") -> None:
        with self._lock:
            self._subscriptions[key] = (*self._subscriptions.get(key, ()), subscription)

    def _detach(self, key: str, subscription: "InMemorySubscription") -> None:
        with self._lock:
            subscribers = list(self._subscriptions.get(key, ()))
            if subscription in subscribers:
                subscribers.remove(subscription)
                self._subscriptions[key] = tuple(subscribers)

    def _deliver(self, key: str, payload: bytes) -> None:
        for subscription in self._subscriptions.get(key, ()):
            subscription._put(payload)


class InMemorySubscription(Subscription):
    """A subscription of :class:`InMemoryTransport`: a bounded queue that drops the oldest."""

    def __init__(self, hub: InMemoryHub, key: str, capacity: int) -> None:
        """Create and attach a subscription; use :meth:`InMemoryTransport.subscribe` instead.

        Args:
            hub: the hub to attach to.
            key: the key expression.
            capacity: payloads held before the oldest is dropped.
        """
        self._hub = hub
        self._key = key
        self._queue: deque[bytes] = deque(maxlen=capacity)
        self._lock = threading.Lock()
        self._ready = threading.Condition(self._lock)
        self._waiting = 0  # threads in wait(): a put notifies only when there are some
        self._overflowed = 0
        self._closed = False
        hub._attach(key, self)

    @property
    def overflowed(self) -> int:
        """Payloads dropped because the queue was full."""
        return self._overflowed

    def drain(self) -> list[bytes]:
        """See :meth:`Subscription.drain`."""
        # Without the lock: the queue's append and popleft are atomic, and this is the only
        # consumer; what a publisher appends meanwhile stays for the next call.
        return _take_all(self._queue)

    def wait(self, timeout_s: float) -> list[bytes]:
        """See :meth:`Subscription.wait`."""
        with self._ready:
            self._waiting += 1
            try:
                arrived = self._ready.wait_for(lambda: bool(self._queue), timeout=timeout_s)
            finally:
                self._waiting -= 1
            if not arrived:
                raise LinkTimeoutError(
                    f"nothing received on {self._key!r} within timeout_s={timeout_s}"
                )
        return _take_all(self._queue)

    def close(self) -> None:
        """See :meth:`Subscription.close`."""
        if not self._closed:
            self._closed = True
            self._hub._detach(self._key, self)

    def _put(self, payload: bytes) -> None:
        # The append is atomic; the lock is taken only to wake a waiter. A waiter counts
        # itself under the lock before it checks the queue, so either it sees this payload or
        # this sees it waiting.
        queue = self._queue
        if len(queue) == queue.maxlen:
            self._overflowed += 1
        queue.append(payload)
        if self._waiting:
            with self._ready:
                self._ready.notify_all()


def _take_all(queue: deque[bytes]) -> list[bytes]:
    """Pop what ``queue`` holds now, oldest first (its only consumer; no lock needed)."""
    n = len(queue)
    if n == 0:
        return []
    pop = queue.popleft
    if n == 1:
        return [pop()]
    return [pop() for _ in range(n)]


class InMemoryTransport(Transport):
    """A transport within one process, for tests and single-process lockstep experiments.

    Delivery is immediate and synchronous: a payload published is in every matching
    subscription when ``publish`` returns. Congestion control is recorded but nothing blocks;
    a full subscription drops its oldest payload.
    """

    def __init__(
        self, hub: InMemoryHub, *, subscription_capacity: int = DEFAULT_SUBSCRIPTION_CAPACITY
    ) -> None:
        """Join a hub.

        Args:
            hub: the hub shared with the other side(s).
            subscription_capacity: payloads each subscription holds before dropping the oldest.

        Raises:
            ConfigError: if ``subscription_capacity`` is not a positive integer.
        """
        check_number(
            "InMemoryTransport.subscription_capacity",
            subscription_capacity,
            ge=1,
            le=10**7,
            integer=True,
        )
        self._hub = hub
        self._capacity = subscription_capacity
        self._advertised: dict[str, Congestion] = {}
        self._subscriptions: list[InMemorySubscription] = []
        self._closed = False

    def advertise(self, key: str, congestion: Congestion = "drop") -> None:
        """See :meth:`Transport.advertise`."""
        self._check_open()
        advertise_once(self._advertised, key, congestion)

    def publish(self, key: str, payload: bytes) -> None:
        """See :meth:`Transport.publish`."""
        if self._closed:
            self._check_open()
        if key not in self._advertised:
            self.advertise(key)
        if type(payload) is not bytes:
            payload = bytes(payload)
        for subscription in self._hub._subscriptions.get(key, ()):  # the hub's _deliver, inline
            subscription._put(payload)

    def subscribe(self, key: str) -> InMemorySubscription:
        """See :meth:`Transport.subscribe`."""
        self._check_open()
        subscription = InMemorySubscription(self._hub, key, self._capacity)
        self._subscriptions.append(subscription)
        return subscription

    def close(self) -> None:
        """See :meth:`Transport.close`."""
        if self._closed:
            return
        self._closed = True
        for subscription in self._subscriptions:
            subscription.close()
        self._subscriptions.clear()

    def _check_open(self) -> None:
        if self._closed:
            raise TransportError("InMemoryTransport is closed")


def advertise_once(advertised: dict[str, Congestion], key: str, congestion: Congestion) -> bool:
    """Record that ``key`` is advertised with ``congestion``; shared by the transports.

    Args:
        advertised: key → congestion of the keys advertised so far (updated).
        key: the key expression.
        congestion: the congestion control asked for.

    Returns:
        True if the key is new (the caller must declare its publisher), False if it was
        already advertised with the same congestion control.

    Raises:
        ConfigError: if ``congestion`` is unknown or differs from the one already recorded.
    """
    check_choice("Transport.advertise.congestion", congestion, CONGESTIONS)
    previous = advertised.get(key)
    if previous is None:
        advertised[key] = congestion
        return True
    if previous != congestion:
        raise ConfigError(
            f"key {key!r} is already advertised with congestion={previous!r}; "
            f"asked for {congestion!r}"
        )
    return False


def poll_until_deadline(subscription: Subscription, timeout_s: float, key: str) -> list[bytes]:
    """Implement :meth:`Subscription.wait` by polling :meth:`Subscription.drain`.

    Args:
        subscription: the subscription to poll.
        timeout_s: longest time to wait [s].
        key: the key expression, for the error message.

    Returns:
        The payloads, at least one.

    Raises:
        ConfigError: if ``timeout_s`` is negative or not finite.
        LinkTimeoutError: if nothing arrived within ``timeout_s``.
    """
    check_number("Subscription.wait.timeout_s", timeout_s, ge=0.0, le=1e9)
    deadline_s = time.monotonic() + timeout_s
    while True:
        payloads = subscription.drain()
        if payloads:
            return payloads
        remaining_s = deadline_s - time.monotonic()
        if remaining_s <= 0.0:
            raise LinkTimeoutError(f"nothing received on {key!r} within timeout_s={timeout_s}")
        time.sleep(min(WAIT_POLL_S, remaining_s))
