"""The link in lockstep: simulated-time delivery that is exact in one process and across two.

Each side publishes one *frame* per tick on its lockstep key. A frame says "I have finished
tick k" and carries the messages that side sent during tick k, each with the tick at which the
impairment (drawn at the sender, seeded) says it is due at the peer:

    msgpack array [k, period_ns, min_delay_ticks, [[due_tick, payload], ...]]

At tick k a side first waits until it holds the peer's frames up to tick k − L, where L >= 1 is
the smallest delay the peer's impairment can draw (``min_delay_ticks``, learnt from the peer's
first frame; 1 until then), then takes every held message due at or before k, in (due tick,
send order). L only decides how far a side may run ahead, never what is delivered when. A
message sent at tick k with a delay of d ticks is therefore used at tick k + d exactly, whether
the peer is a function call away (in-memory transport) or in another process over Zenoh; the
wall clock never enters.

A side that stops publishes a last frame with tick ``FINAL_TICK`` so that its peer never waits
for it again.

A side that must wait has nothing else to do: it sleeps in the transport until the frame comes
(:meth:`Subscription.wait_next`; over Zenoh, in the subscriber's channel, woken by the sample)
rather than polling, which on a small host takes the CPU that the peer and Zenoh's threads need
to deliver that very frame.
"""

from __future__ import annotations

import heapq
import time
from typing import Any, Final

import msgpack

from telerehab.errors import ConfigError, LinkTimeoutError, MessageError
from telerehab.link.endpoint import ROLES, Role
from telerehab.link.impairment import Impairment
from telerehab.link.keys import KEY_PREFIX, validate_session_id
from telerehab.link.transport import Subscription, Transport

_unpackb: Final = msgpack.unpackb

FINAL_TICK: Final = 2**62
"""Tick of a side's last frame: "I will send nothing more"."""
_NS_PER_S: Final = 1_000_000_000


def lockstep_key(session_id: str, role: Role) -> str:
    """Key expression of the lockstep frames a side publishes.

    Args:
        session_id: the session id.
        role: the publishing side.

    Returns:
        ``telerehab/<session>/ls/cmd`` for the master, ``telerehab/<session>/ls/fb`` for the slave.
    """
    suffix = "cmd" if role == "master" else "fb"
    return f"{KEY_PREFIX}/{validate_session_id(session_id)}/ls/{suffix}"


class LockstepLink:
    """One side's lockstep link over any :class:`Transport`.

    Per tick, in this order: ``begin(k)`` (wait for the peer, take what is due), compute,
    ``send(payload, k)`` for each message, ``end(k)`` (publish the frame). ``close()`` at the end.

    Args:
        transport: the transport (in-memory or Zenoh); not owned.
        session_id: the session id.
        role: ``"master"`` or ``"slave"``.
        impairment: the outgoing direction's impairment, on the lockstep time base.
        period_s: the loop period [s]; the peer's must be the same.
        peer_timeout_s: longest wall-clock wait for a peer frame before giving up [s].
    """

    def __init__(
        self,
        transport: Transport,
        session_id: str,
        role: Role,
        impairment: Impairment,
        *,
        period_s: float,
        peer_timeout_s: float = 10.0,
    ) -> None:
        if role not in ROLES:
            raise ConfigError(f"LockstepLink role={role!r} is invalid; allowed: {ROLES}")
        if not impairment.lockstep:
            raise ConfigError("LockstepLink needs an impairment on the lockstep time base")
        peer: Role = "slave" if role == "master" else "master"
        self._out_key = lockstep_key(session_id, role)
        self._in_key = lockstep_key(session_id, peer)
        self._transport = transport
        self._impairment = impairment
        self._lookahead = 1
        self._min_delay = impairment.min_delay_ticks()
        self._period_ns = round(period_s * _NS_PER_S)
        self._peer_timeout_s = peer_timeout_s
        transport.advertise(self._out_key, "block")
        self._subscription: Subscription = transport.subscribe(self._in_key)
        self._held: list[tuple[int, int, bytes]] = []
        self._order = 0
        self._peer_done = -1
        self._outbox: list[list[Any]] = []
        self._pack_frame = msgpack.Packer(use_bin_type=True).pack
        self._publish = transport.publish
        self._drain = self._subscription.drain
        self._schedule = impairment.schedule
        self._frames_sent = 0
        self._closed = False
        self._timed_out = False
        self.wait_s = 0.0
        """Wall time spent waiting for the peer so far [s]."""

    @property
    def out_key(self) -> str:
        """Key this side publishes its frames on."""
        return self._out_key

    @property
    def in_key(self) -> str:
        """Key of the peer's frames."""
        return self._in_key

    @property
    def impairment(self) -> Impairment:
        """The outgoing impairment (its counters say what was lost)."""
        return self._impairment

    @property
    def peer_done_tick(self) -> int:
        """The last tick the peer has finished, as far as this side knows."""
        return self._peer_done

    @property
    def peer_finished(self) -> bool:
        """Whether the peer has published its last frame."""
        return self._peer_done >= FINAL_TICK

    def begin(self, tick: int) -> list[bytes]:
        """Wait for the peer's frames up to ``tick − lookahead``; take every message now due.

        Args:
            tick: the tick about to run.

        Returns:
            The payloads due at or before ``tick``, in delivery order.

        Raises:
            LinkTimeoutError: if the peer sent no frame for ``peer_timeout_s``.
            MessageError: if a frame is malformed or the peer's period differs.
        """
        frames = self._drain()
        if frames:
            self._absorb(frames)
        if self._peer_done < tick - self._lookahead:
            self._wait_for(tick - self._lookahead)
        held = self._held
        if not held or held[0][0] > tick:
            return []
        due: list[bytes] = []
        while held and held[0][0] <= tick:
            due.append(heapq.heappop(held)[2])
        return due

    def send(self, payload: bytes, tick: int) -> bool:
        """Hand one message to the impaired outgoing stream; it goes out with this tick's frame.

        Args:
            payload: the encoded message.
            tick: the current tick.

        Returns:
            True if it will be delivered, False if the impairment lost it.
        """
        due = self._schedule(tick)
        if due is None:
            return False
        self._outbox.append([due if type(due) is int else int(due), payload])
        return True

    def end(self, tick: int) -> None:
        """Publish this tick's frame (even with no message in it: it paces the peer).

        Args:
            tick: the tick just computed.
        """
        # One Packer per link (what msgpack.packb builds per call), the same bytes.
        frame: bytes = self._pack_frame([tick, self._period_ns, self._min_delay, self._outbox])
        self._publish(self._out_key, frame)
        self._outbox = []
        self._frames_sent += 1

    def close(self) -> None:
        """Publish the final frame (the peer stops waiting for this side) and unsubscribe."""
        if self._closed:
            return
        self._closed = True
        if not self._timed_out:  # after a timeout the transport may be closed (wait_next)
            self.end(FINAL_TICK)
        self._subscription.close()

    def _wait_for(self, need: int) -> None:
        start = time.perf_counter()
        deadline = start + self._peer_timeout_s
        while self._peer_done < need:
            remaining = deadline - time.perf_counter()
            if remaining <= 0.0:
                self._timed_out = True
                raise LinkTimeoutError(
                    f"lockstep: no frame from the peer on {self._in_key!r} for "
                    f"{self._peer_timeout_s} s (waiting for its tick {need}, "
                    f"have {self._peer_done})"
                )
            try:
                payloads = self._subscription.wait_next(remaining)
            except LinkTimeoutError:
                continue
            self._absorb(payloads)
        self.wait_s += time.perf_counter() - start

    def _absorb(self, frames: list[bytes]) -> None:
        held = self._held
        for raw in frames:
            try:
                # use_list=True and raw=False are msgpack's defaults (keywords cost a parse).
                tick, period_ns, min_delay, items = _unpackb(raw)
                if period_ns != self._period_ns and tick != FINAL_TICK:
                    raise MessageError(
                        f"lockstep: the peer's period is {period_ns} ns, this side's "
                        f"{self._period_ns} ns; both sides must use the same timestep"
                    )
                if type(min_delay) is not int or min_delay < 1:
                    raise MessageError(f"lockstep: the peer's min_delay_ticks {min_delay!r} < 1")
                self._lookahead = min_delay
                for due, payload in items:
                    heapq.heappush(
                        held,
                        (
                            due if type(due) is int else int(due),
                            self._order,
                            payload if type(payload) is bytes else bytes(payload),
                        ),
                    )
                    self._order += 1
            except (ValueError, TypeError, msgpack.UnpackException) as exc:
                raise MessageError(
                    f"lockstep: malformed frame on {self._in_key!r}: {exc}"
                ) from exc
            if tick > self._peer_done:
                self._peer_done = tick
