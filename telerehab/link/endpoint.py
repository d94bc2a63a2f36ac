"""One side of the link: its outgoing stream goes through an Impairment, then the transport."""

from typing import Final, Literal

from telerehab.errors import ConfigError
from telerehab.link.impairment import Impairment
from telerehab.link.keys import command_key, feedback_key
from telerehab.link.transport import Congestion, Subscription, Transport

Role = Literal["master", "slave"]
"""``master`` sends commands and receives feedback; ``slave`` the reverse."""
ROLES: Final[tuple[Role, ...]] = ("master", "slave")


class LinkEndpoint:
    """One side of the link over any :class:`Transport`, with impairment injected at the sender.

    Delay, jitter and loss are added on top of whatever the real network does: a message handed
    to :meth:`send` waits in the impairment and reaches the transport at the :meth:`tick` at
    which it is due. The endpoint moves bytes only; encoding and checking belong to
    ``codec.py`` and :class:`~telerehab.link.receiver.LinkReceiver`.

    Per loop iteration, in this order: ``tick(now)`` (release what is due), ``receive()``,
    compute, ``send(payload, now)``. Then in lockstep a message sent at tick k with a delay of
    d ticks is received at tick k + d, on an in-memory transport exactly, over Zenoh once it
    has crossed the network.

    The endpoint does not own the transport: close the transport yourself.
    """

    def __init__(
        self,
        transport: Transport,
        session_id: str,
        role: Role,
        impairment: Impairment,
        *,
        congestion: Congestion = "drop",
    ) -> None:
        """Advertise the outgoing key and subscribe to the incoming one.

        Args:
            transport: the transport to use.
            session_id: the session id (builds both keys).
            role: ``"master"`` or ``"slave"``.
            impairment: the impairment of the outgoing direction (its time base sets what
                ``now`` means: ticks or monotonic seconds).
            congestion: congestion control of the outgoing stream.

        Raises:
            ConfigError: if the session id or role is invalid.
        """
        if role not in ROLES:
            raise ConfigError(f"LinkEndpoint role={role!r} is invalid; allowed: {ROLES}")
        if role == "master":
            self._out_key, self._in_key = command_key(session_id), feedback_key(session_id)
        else:
            self._out_key, self._in_key = feedback_key(session_id), command_key(session_id)
        self._transport = transport
        self._impairment = impairment
        transport.advertise(self._out_key, congestion)
        self._subscription: Subscription = transport.subscribe(self._in_key)
        self._published = 0

    @property
    def out_key(self) -> str:
        """Key expression this side publishes on."""
        return self._out_key

    @property
    def in_key(self) -> str:
        """Key expression this side receives on."""
        return self._in_key

    @property
    def impairment(self) -> Impairment:
        """The impairment of the outgoing direction (its counters say what was lost)."""
        return self._impairment

    @property
    def subscription(self) -> Subscription:
        """The incoming subscription (e.g. for :meth:`Subscription.wait` at start-up)."""
        return self._subscription

    @property
    def published(self) -> int:
        """Messages released to the transport so far."""
        return self._published

    def send(self, payload: bytes, now: float) -> bool:
        """Hand one encoded message to the impaired outgoing stream.

        Args:
            payload: the encoded message.
            now: current tick (lockstep) or monotonic time [s] (real time).

        Returns:
            True if it will be published, False if the impairment lost it.
        """
        return self._impairment.push(payload, now)

    def tick(self, now: float) -> int:
        """Publish every outgoing message now due.

        Args:
            now: current tick (lockstep) or monotonic time [s] (real time).

        Returns:
            Number of messages published.

        Raises:
            TransportError: if the transport is closed.
        """
        due = self._impairment.pop_due(now)
        for payload in due:
            self._transport.publish(self._out_key, payload)
        self._published += len(due)
        return len(due)

    def receive(self) -> list[bytes]:
        """Take every incoming payload received so far, without blocking.

        Returns:
            The payloads, oldest first.
        """
        return self._subscription.drain()

    def close(self) -> None:
        """Stop receiving (the transport stays open)."""
        self._subscription.close()
