"""What one side holds of the peer's stream: the newest accepted message and when it came."""

from __future__ import annotations

import math
from typing import Generic

from telerehab.link.receiver import LinkReceiver, LinkStats, MsgT


class Inbox(Generic[MsgT]):
    """Runs each received payload through the receiver and keeps the newest accepted message.

    Args:
        receiver: the side's receiver (commands on the slave, feedback on the master).
        realtime: whether wall-clock delays are meaningful (real-time clock) or tick delays are
            (lockstep).
    """

    def __init__(self, receiver: LinkReceiver[MsgT], realtime: bool) -> None:
        self.receiver: LinkReceiver[MsgT] = receiver
        self.realtime = realtime
        self.latest: MsgT | None = None
        self.latest_time_s = -math.inf
        """The clock's now [s] at which ``latest`` was accepted."""

    def take(self, received: list[bytes], tick: int, now_s: float, wall_ns: int) -> MsgT | None:
        """Check this tick's payloads; return the newest accepted message so far (None: none yet).

        Args:
            received: the payloads due at this tick.
            tick: the loop tick.
            now_s: the clock's now [s].
            wall_ns: the wall clock at this tick [ns].
        """
        receive = self.receiver.receive
        realtime = self.realtime
        for payload in received:
            msg = receive(
                payload,
                wall_time_ns=wall_ns if realtime else None,
                tick=None if realtime else tick,
                now_s=now_s,
            )
            if msg is not None:
                self.latest = msg
                self.latest_time_s = now_s
        return self.latest

    def age_s(self, now_s: float) -> float:
        """Time since the newest message was accepted [s] (inf before the first)."""
        return now_s - self.latest_time_s

    @property
    def accepted(self) -> int:
        """Messages accepted so far."""
        return self.receiver.accepted

    def stats(self) -> LinkStats:
        """The receiver's statistics."""
        return self.receiver.stats()
