"""The link as a loop sees it: take what arrived, send, finish the tick; one per clock."""

from __future__ import annotations

import abc
from typing import Final

from telerehab.config.link import LinkConfig
from telerehab.link.endpoint import LinkEndpoint, Role
from telerehab.link.impairment import Impairment
from telerehab.link.lockstep import LockstepLink
from telerehab.link.transport import Transport
from telerehab.seeding import stream_rng
from telerehab.timing.clock import ClockMode

_DUE_SLACK_S: Final = 1e-7
"""Deadlines are start + k·period in floating point: a message due at a later deadline may come
out a few ulps above it; this slack releases it at that deadline, not one tick later."""


class LinkPort(abc.ABC):
    """What a control loop does with its link each tick: ``begin``, ``send``, ``end``."""

    @abc.abstractmethod
    def begin(self, tick: int, now_s: float) -> list[bytes]:
        """Take the payloads due at this tick.

        Args:
            tick: the tick about to run.
            now_s: the clock's now for it (monotonic deadline [s], or tick × period).

        Returns:
            The payloads, oldest first.
        """

    @abc.abstractmethod
    def send(self, payload: bytes, tick: int, now_s: float) -> None:
        """Send one encoded message (through the outgoing impairment)."""

    @abc.abstractmethod
    def end(self, tick: int, now_s: float) -> None:
        """Finish the tick."""

    @abc.abstractmethod
    def close(self) -> None:
        """Stop (tell the peer, where the protocol has a way to)."""

    @property
    @abc.abstractmethod
    def lost(self) -> int:
        """Messages the outgoing impairment lost so far."""


class RealtimePort(LinkPort):
    """A :class:`LinkEndpoint` on the monotonic clock: what is due is published at once.

    Args:
        endpoint: the endpoint, whose impairment runs on the real-time time base.
    """

    def __init__(self, endpoint: LinkEndpoint) -> None:
        self.endpoint = endpoint

    def begin(self, tick: int, now_s: float) -> list[bytes]:
        """See :meth:`LinkPort.begin`: releases delayed outgoing messages, drains incoming.

        The first payload from the peer starts the outgoing impairment's session time (its
        scheduled outages and delay steps count from there).
        """
        endpoint = self.endpoint
        endpoint.tick(now_s + _DUE_SLACK_S)
        received = endpoint.receive()
        if received and endpoint.impairment.session_origin is None:
            endpoint.impairment.start_session(now_s)
        return received

    def send(self, payload: bytes, tick: int, now_s: float) -> None:
        """See :meth:`LinkPort.send`: a message without delay goes out in this call."""
        self.endpoint.send(payload, now_s)
        self.endpoint.tick(now_s + _DUE_SLACK_S)

    def end(self, tick: int, now_s: float) -> None:
        """See :meth:`LinkPort.end` (nothing to do)."""

    def close(self) -> None:
        """See :meth:`LinkPort.close`."""
        self.endpoint.close()

    @property
    def lost(self) -> int:
        """See :attr:`LinkPort.lost`."""
        return self.endpoint.impairment.lost


class LockstepPort(LinkPort):
    """A :class:`LockstepLink`: delivery by tick, a frame per tick.

    Args:
        link: the lockstep link.
    """

    def __init__(self, link: LockstepLink) -> None:
        self.link = link

    def begin(self, tick: int, now_s: float) -> list[bytes]:
        """See :meth:`LinkPort.begin` (waits for the peer when it is behind).

        The first payload due starts the outgoing impairment's session time, as in real time.
        """
        received = self.link.begin(tick)
        if received and self.link.impairment.session_origin is None:
            self.link.impairment.start_session(tick)
        return received

    def send(self, payload: bytes, tick: int, now_s: float) -> None:
        """See :meth:`LinkPort.send`."""
        self.link.send(payload, tick)

    def end(self, tick: int, now_s: float) -> None:
        """See :meth:`LinkPort.end`: publishes the tick's frame."""
        self.link.end(tick)

    def close(self) -> None:
        """See :meth:`LinkPort.close`: the final frame."""
        self.link.close()

    @property
    def lost(self) -> int:
        """See :attr:`LinkPort.lost`."""
        return self.link.impairment.lost


def make_port(
    transport: Transport,
    link: LinkConfig,
    role: Role,
    clock: ClockMode,
    period_s: float,
    seed: int,
) -> LinkPort:
    """The link port of one side on ``transport``.

    Args:
        transport: in-memory or Zenoh.
        link: the side's link config (session, its outgoing impairment).
        role: ``"master"`` or ``"slave"``.
        clock: ``"realtime"`` (a :class:`LinkEndpoint`) or ``"lockstep"`` (a
            :class:`LockstepLink`).
        period_s: the loop period [s].
        seed: the session seed (the impairment's stream).

    Returns:
        The port.
    """
    rng = stream_rng(seed, "cmd_link" if role == "master" else "fb_link")
    if clock == "lockstep":
        impairment = Impairment(link.impairment, rng, tick_period_s=period_s)
        return LockstepPort(
            LockstepLink(
                transport,
                link.session_id,
                role,
                impairment,
                period_s=period_s,
                peer_timeout_s=link.lockstep_peer_timeout_s,
            )
        )
    impairment = Impairment(link.impairment, rng)
    return RealtimePort(LinkEndpoint(transport, link.session_id, role, impairment))
