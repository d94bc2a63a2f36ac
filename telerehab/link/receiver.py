"""Receiving end of one link stream: decode, check session and sequence, keep statistics."""

import logging
import time
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Final, Generic, TypeVar

import numpy as np

from telerehab.link.codec import decode_command, decode_feedback
from telerehab.link.keys import validate_session_id
from telerehab.link.messages import (
    CommandMsg,
    FeedbackMsg,
    MessageRejectedError,
    RejectReason,
)
from telerehab.validation import bounded, check_fields

_LOG = logging.getLogger(__name__)

MsgT = TypeVar("MsgT", CommandMsg, FeedbackMsg)

_NS_PER_MS: Final = 1e6
_MAX_WINDOW: Final = 1_000_000
_RETIRED_EPOCHS: Final = 64
PEER_SILENCE_MIN_S: Final = 0.002
"""Shortest silence of the peer that may count as a lost link (the watchdog's range) [s]."""
PEER_SILENCE_MAX_S: Final = 10.0
"""Longest silence of the peer that may be required before it counts as lost [s]."""


@dataclass(frozen=True, slots=True)
class ReceiverConfig:
    """How a :class:`LinkReceiver` judges and measures what it receives.

    Attributes:
        session_id: the only session accepted; others are rejected as WRONG_SESSION.
        tick_period_s: control period of the lockstep clock, to turn tick delays into time [s].
        deadline_s: a message whose one-way delay exceeds this is counted as late (it is still
            accepted: what to do with old data is the controller's business) [s].
        delay_window: number of most recent delay samples kept per clock (ring buffer).
        replay_window: how many sequence numbers below the newest accepted one are remembered,
            to tell a first out-of-order arrival from a duplicate.
        takeover_silence_s: a message of a new stream epoch (a restarted sender) is accepted
            only when the current epoch has sent nothing accepted for this long; before that
            it is rejected as FOREIGN_STREAM [s]. Use the slave's watchdog timeout.
    """

    session_id: str
    tick_period_s: float = bounded(0.001, gt=0.0, le=10.0)
    deadline_s: float = bounded(0.1, gt=0.0, le=3600.0)
    delay_window: int = bounded(4096, ge=1, le=_MAX_WINDOW)
    replay_window: int = bounded(1024, ge=1, le=_MAX_WINDOW)
    takeover_silence_s: float = bounded(0.05, ge=PEER_SILENCE_MIN_S, le=PEER_SILENCE_MAX_S)

    def __post_init__(self) -> None:
        """Validate every field.

        Raises:
            ConfigError: naming the field, its value and the allowed range.
        """
        validate_session_id(self.session_id)
        check_fields(self)


@dataclass(frozen=True, slots=True)
class DelayStats:
    """One-way delay over the most recent accepted messages of one clock.

    All values are NaN when ``samples`` is 0.

    Attributes:
        samples: number of delay samples the figures are computed over (<= the window).
        mean_ms: mean one-way delay [ms].
        p50_ms: median one-way delay [ms].
        p99_ms: 99th percentile of the one-way delay [ms].
        max_ms: largest one-way delay in the window [ms].
    """

    samples: int
    mean_ms: float
    p50_ms: float
    p99_ms: float
    max_ms: float


@dataclass(frozen=True, slots=True)
class LinkStats:
    """A snapshot of a receiver's counters.

    Every call to :meth:`LinkReceiver.receive` counts once in ``received`` and then either once
    in ``accepted`` or once in ``rejected[reason]``.

    Attributes:
        received: messages handed to the receiver.
        accepted: messages that passed every check and were returned.
        dropped: sequence numbers skipped by accepted messages (``seq`` jumped by more than
            one); a skipped message that shows up later still counts here, since it never
            reached the controller, and also in ``out_of_order``.
        late: accepted messages whose one-way delay exceeded ``deadline_s`` on either clock.
        out_of_order: first arrivals of a sequence number below the newest accepted one; they
            are rejected (STALE_OR_REPLAYED) because newer data was already delivered.
        rejected: rejections by reason; every reason is present, zeros included.
        wall_delay: delay from ``sender_wall_time_ns`` to the receive wall time (needs clocks
            synchronised across hosts; exact within one host).
        tick_delay: delay from ``sender_tick`` to the receiver's current tick, times
            ``tick_period_s`` (the lockstep clock).
        stream_restarts: times a new stream epoch (a restarted sender) was taken over.
    """

    received: int
    accepted: int
    dropped: int
    late: int
    out_of_order: int
    rejected: Mapping[RejectReason, int]
    wall_delay: DelayStats
    tick_delay: DelayStats
    stream_restarts: int = 0

    @property
    def rejected_total(self) -> int:
        """All rejections, whatever the reason."""
        return sum(self.rejected.values())


class _DelayRing:
    """Fixed-size ring buffer of delay samples [ms]; memory never grows.

    A preallocated list, not a numpy array: storing one Python float per message into a list
    costs a fraction of a numpy item assignment; :meth:`stats` converts once.
    """

    def __init__(self, size: int) -> None:
        self._samples_ms = [0.0] * size
        self._size = size
        self._next = 0
        self._filled = 0

    def add(self, delay_ms: float) -> None:
        index = self._next
        self._samples_ms[index] = delay_ms
        index += 1
        self._next = 0 if index == self._size else index
        if self._filled < self._size:
            self._filled += 1

    def stats(self) -> DelayStats:
        if self._filled == 0:
            nan = float("nan")
            return DelayStats(0, nan, nan, nan, nan)
        window = np.array(self._samples_ms[: self._filled], dtype=np.float64)
        p50, p99 = np.percentile(window, [50.0, 99.0])
        return DelayStats(
            self._filled, float(window.mean()), float(p50), float(p99), float(window.max())
        )


class LinkReceiver(Generic[MsgT]):
    """Turns received bytes into validated messages of one stream, or counts why not.

    Checks, in order: the codec's checks, the session id (WRONG_SESSION), then the sequence
    number: a message is accepted only if its ``seq`` is above every seq accepted so far, so a
    duplicate, a replay or a message overtaken by a newer one is rejected as
    STALE_OR_REPLAYED. The first message accepted may carry any seq (the peer may have started
    earlier).

    Each sender stamps its stream with a random epoch. A message of another epoch is rejected
    (FOREIGN_STREAM) while the current sender is alive; once the current epoch has been silent
    for ``takeover_silence_s`` the new epoch is taken over, its seq counted afresh, and the old
    epoch retired: anything later from a retired epoch is STALE_OR_REPLAYED.

    Not thread-safe: call it from the loop that uses the messages.
    """

    def __init__(self, decoder: Callable[[bytes], MsgT], config: ReceiverConfig) -> None:
        """Create a receiver.

        Args:
            decoder: ``decode_command`` or ``decode_feedback``.
            config: session, deadlines and window sizes.
        """
        self._decoder: Callable[[bytes], MsgT] = decoder
        self._config = config
        self._session_id = config.session_id  # the per-message fields, looked up once
        self._tick_period_s = config.tick_period_s
        self._received = 0
        self._accepted = 0
        self._dropped = 0
        self._late = 0
        self._out_of_order = 0
        self._rejected = dict.fromkeys(RejectReason, 0)
        self._wall_ring = _DelayRing(config.delay_window)
        self._tick_ring = _DelayRing(config.delay_window)
        self._deadline_ms = config.deadline_s * 1e3
        self._last_seq: int | None = None
        # Bit i set: seq (last_seq - i) was received. Bounded to replay_window bits.
        self._seen_bits = 0
        self._seen_mask = (1 << config.replay_window) - 1
        self._last_error: MessageRejectedError | None = None
        self._epoch: int | None = None
        self._last_accept_s = -float("inf")
        self._retired: deque[int] = deque(maxlen=_RETIRED_EPOCHS)
        self._restarts = 0

    @staticmethod
    def for_commands(config: ReceiverConfig) -> "LinkReceiver[CommandMsg]":
        """A receiver of master→slave commands (the slave's side).

        Args:
            config: session, deadlines and window sizes.

        Returns:
            The receiver.
        """
        return LinkReceiver(decode_command, config)

    @staticmethod
    def for_feedback(config: ReceiverConfig) -> "LinkReceiver[FeedbackMsg]":
        """A receiver of slave→master feedback (the master's side).

        Args:
            config: session, deadlines and window sizes.

        Returns:
            The receiver.
        """
        return LinkReceiver(decode_feedback, config)

    @property
    def config(self) -> ReceiverConfig:
        """The configuration this receiver was built with."""
        return self._config

    @property
    def accepted(self) -> int:
        """Messages accepted so far (cheap: for per-tick use, unlike :meth:`stats`)."""
        return self._accepted

    @property
    def last_accepted_seq(self) -> int | None:
        """Sequence number of the newest accepted message; None before the first one."""
        return self._last_seq

    @property
    def last_error(self) -> MessageRejectedError | None:
        """The most recent rejection with its evidence; None if nothing was rejected."""
        return self._last_error

    def receive(
        self,
        data: bytes,
        *,
        wall_time_ns: int | None = None,
        tick: int | None = None,
        now_s: float | None = None,
    ) -> MsgT | None:
        """Decode and check one received payload.

        Args:
            data: the payload as received.
            wall_time_ns: receive time on the wall clock (``time.time_ns()``) [ns]; if given,
                the wall-clock one-way delay is recorded and checked against the deadline.
            tick: the receiver's current tick on the lockstep clock; if given, the tick delay
                is recorded and checked against the deadline.
            now_s: the receiver's clock for the epoch takeover rule [s]; by default
                ``tick * tick_period_s`` when ``tick`` is given, else ``time.monotonic()``.

        Returns:
            The message if accepted, None if rejected (see :attr:`last_error` and
            :meth:`stats`). Never raises for bad input.
        """
        self._received += 1
        try:
            msg = self._decoder(data)
            if msg.session_id != self._session_id:
                raise MessageRejectedError(
                    RejectReason.WRONG_SESSION,
                    "message of another session",
                    field="sid",
                    value=msg.session_id,
                    allowed=repr(self._config.session_id),
                )
            if now_s is None:
                now_s = tick * self._tick_period_s if tick is not None else time.monotonic()
            if msg.epoch != self._epoch:
                self._check_epoch(msg.epoch, now_s)
            seq = msg.seq
            last = self._last_seq
            if last is not None and seq == last + 1:  # the common case, without the call
                self._seen_bits = ((self._seen_bits << 1) | 1) & self._seen_mask
                self._last_seq = seq
            else:
                self._check_seq(seq)
            self._last_accept_s = now_s
        except MessageRejectedError as error:
            self._reject(error)
            return None
        self._accepted += 1
        late = False
        if wall_time_ns is not None:
            delay_ms = (wall_time_ns - msg.sender_wall_time_ns) / _NS_PER_MS
            self._wall_ring.add(delay_ms)
            late = delay_ms > self._deadline_ms
        if tick is not None:
            delay_ms = (tick - msg.sender_tick) * self._tick_period_s * 1e3
            self._tick_ring.add(delay_ms)
            late = late or delay_ms > self._deadline_ms
        if late:
            self._late += 1
        return msg

    def stats(self) -> LinkStats:
        """Take a snapshot of the counters and delay statistics (not for every tick: O(window)).

        Returns:
            The snapshot.
        """
        return LinkStats(
            received=self._received,
            accepted=self._accepted,
            dropped=self._dropped,
            late=self._late,
            out_of_order=self._out_of_order,
            rejected=MappingProxyType(dict(self._rejected)),
            wall_delay=self._wall_ring.stats(),
            tick_delay=self._tick_ring.stats(),
            stream_restarts=self._restarts,
        )

    def _check_epoch(self, epoch: int, now_s: float) -> None:
        """Take over a new stream epoch if the current one fell silent, else raise."""
        if self._epoch is None:
            self._epoch = epoch
            return
        if epoch in self._retired:
            raise MessageRejectedError(
                RejectReason.STALE_OR_REPLAYED,
                "message of a retired stream epoch",
                field="ep",
                value=epoch,
                allowed=f"{self._epoch} (the current epoch) or a new one",
            )
        silent_s = now_s - self._last_accept_s
        if silent_s < self._config.takeover_silence_s:
            raise MessageRejectedError(
                RejectReason.FOREIGN_STREAM,
                f"another sender's stream while epoch {self._epoch} is alive "
                f"(silent {silent_s * 1e3:.1f} ms)",
                field="ep",
                value=epoch,
                allowed=f"{self._epoch} until it is silent for {self._config.takeover_silence_s} s",
            )
        self._retired.append(self._epoch)
        self._epoch = epoch
        self._last_seq = None
        self._seen_bits = 0
        self._restarts += 1
        _LOG.info("link %s: took over stream epoch %d", self._config.session_id, epoch)

    def _check_seq(self, seq: int) -> None:
        """Accept ``seq`` (updating the window and the drop count) or raise STALE_OR_REPLAYED."""
        last = self._last_seq
        if last is None:
            self._last_seq = seq
            self._seen_bits = 1
            return
        if seq > last:
            step = seq - last
            self._dropped += step - 1
            if step > self._config.replay_window:
                self._seen_bits = 1
            else:
                self._seen_bits = ((self._seen_bits << step) | 1) & self._seen_mask
            self._last_seq = seq
            return
        offset = last - seq
        if offset < self._config.replay_window and not (self._seen_bits >> offset) & 1:
            self._seen_bits |= 1 << offset
            self._out_of_order += 1
            detail = "arrived after a newer message"
        else:
            detail = "duplicate, replayed or too old"
        raise MessageRejectedError(
            RejectReason.STALE_OR_REPLAYED,
            detail,
            field="seq",
            value=seq,
            allowed=f"> {last} (the last accepted seq)",
        )

    def _reject(self, error: MessageRejectedError) -> None:
        """Count a rejection; log the 1st, 2nd, 4th, 8th, ... of each reason."""
        self._last_error = error
        count = self._rejected[error.reason] + 1
        self._rejected[error.reason] = count
        if count & (count - 1) == 0:
            _LOG.warning(
                "link %s: rejected message #%d for %s: %s",
                self._config.session_id,
                count,
                error.reason.name,
                error,
            )
