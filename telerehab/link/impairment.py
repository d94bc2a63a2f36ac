"""Seeded delay, jitter and loss for one direction of the link, in lockstep ticks or real time."""

import bisect
import heapq
import math
from dataclasses import dataclass
from typing import Final, Literal

import numpy as np

from telerehab.errors import ConfigError
from telerehab.validation import bounded, check_fields, check_number

JitterDistribution = Literal["uniform", "normal"]
"""``uniform``: delay_s + U(-jitter_s, +jitter_s); ``normal``: delay_s + N(0, jitter_s²)."""
LossModel = Literal["none", "bernoulli", "gilbert_elliott"]
"""``bernoulli``: independent losses; ``gilbert_elliott``: two-state Markov burst losses."""

JITTER_DISTRIBUTIONS: Final[tuple[JitterDistribution, ...]] = ("uniform", "normal")
LOSS_MODELS: Final[tuple[LossModel, ...]] = ("none", "bernoulli", "gilbert_elliott")
DELAY_MAX_S: Final = 10.0
"""Largest configurable fixed delay and jitter [s]."""
DEFAULT_CAPACITY: Final = 65536
"""Default largest number of messages in flight per direction."""
SCHEDULE_MAX_S: Final = 86400.0
"""Latest session time a scheduled outage or delay step may name [s]."""
MAX_SCHEDULE_ENTRIES: Final = 10_000
"""Most outages, and most delay steps, one impairment may schedule."""


@dataclass(frozen=True, slots=True)
class ImpairmentConfig:
    """Delay, jitter and loss injected on one direction of the link, at the sender.

    The one-way delay of a message is ``delay_s`` plus a jitter sample, clipped at 0 (so with
    ``uniform`` jitter larger than ``delay_s`` the distribution is not symmetric any more). In
    lockstep it is rounded to the nearest whole number of ticks, at least 1.

    Attributes:
        delay_s: fixed one-way delay, in [0, 10] [s].
        jitter_s: half-width (uniform) or standard deviation (normal) of the jitter, in
            [0, 10] [s].
        jitter_distribution: ``"uniform"`` or ``"normal"``.
        loss: ``"none"``, ``"bernoulli"`` (each message lost with ``loss_prob``) or
            ``"gilbert_elliott"`` (a good and a bad state with their own loss probabilities).
        loss_prob: Bernoulli loss probability, in [0, 1]; used only by ``"bernoulli"``.
        ge_p_good_to_bad: Gilbert–Elliott probability per message of going good → bad, [0, 1].
        ge_p_bad_to_good: probability per message of going bad → good, in [0, 1]; the mean
            burst length in the bad state is 1 / ge_p_bad_to_good messages.
        ge_loss_in_bad: loss probability in the bad state, in [0, 1].
        ge_loss_in_good: loss probability in the good state, in [0, 1].
        preserve_order: if True a message is never delivered before one sent earlier
            (delivery time = max(own, previous delivery)), like a TCP stream; if False jitter
            reorders messages, like UDP.
        outages_s: ``(start_s, end_s)`` windows of *session time* during which every message
            this side sends is lost (the link is cut in this direction), sorted and not
            overlapping; for fault injection (``telerehab experiment faults``). Session time
            is the sender's loop time since the first message from its peer arrived
            (:meth:`Impairment.start_session`); before that no window applies.
        delay_steps_s: ``(at_s, delay_s)`` steps of the fixed delay in session time: from
            ``at_s`` on, ``delay_s`` replaces ``delay_s`` above (jitter still adds on top);
            times strictly increasing, delays in [0, 10] s. The delay of the link changed at
            run time, on a schedule.
    """

    delay_s: float = bounded(0.0, ge=0.0, le=DELAY_MAX_S)
    jitter_s: float = bounded(0.0, ge=0.0, le=DELAY_MAX_S)
    jitter_distribution: JitterDistribution = "uniform"
    loss: LossModel = "none"
    loss_prob: float = bounded(0.0, ge=0.0, le=1.0)
    ge_p_good_to_bad: float = bounded(0.0, ge=0.0, le=1.0)
    ge_p_bad_to_good: float = bounded(1.0, ge=0.0, le=1.0)
    ge_loss_in_bad: float = bounded(1.0, ge=0.0, le=1.0)
    ge_loss_in_good: float = bounded(0.0, ge=0.0, le=1.0)
    preserve_order: bool = True
    outages_s: tuple[tuple[float, float], ...] = bounded((), ge=0.0, le=SCHEDULE_MAX_S)
    delay_steps_s: tuple[tuple[float, float], ...] = bounded((), ge=0.0, le=SCHEDULE_MAX_S)

    def __post_init__(self) -> None:
        """Validate every field.

        Raises:
            ConfigError: naming the field, its value and the allowed range.
        """
        check_fields(self)
        for name in ("outages_s", "delay_steps_s"):
            entries = getattr(self, name)
            if len(entries) > MAX_SCHEDULE_ENTRIES:
                raise ConfigError(
                    f"{name} = <{len(entries)} entries>: must have at most "
                    f"{MAX_SCHEDULE_ENTRIES} entries"
                )
        previous_end = -math.inf
        for i, (start, end) in enumerate(self.outages_s):
            if not previous_end <= start < end:
                raise ConfigError(
                    f"outages_s[{i}] = ({start!r}, {end!r}): must have start < end, windows "
                    f"sorted and not overlapping (previous end {previous_end})"
                )
            previous_end = end
        previous_at = -math.inf
        for i, (at, delay) in enumerate(self.delay_steps_s):
            if not delay <= DELAY_MAX_S:
                raise ConfigError(
                    f"delay_steps_s[{i}][1] = {delay!r}: must be <= {DELAY_MAX_S} (a delay [s])"
                )
            if not at > previous_at:
                raise ConfigError(
                    f"delay_steps_s[{i}][0] = {at!r}: must be after the step before "
                    f"(step times strictly increasing, previous {previous_at})"
                )
            previous_at = at

    @property
    def scheduled(self) -> bool:
        """Whether outages or delay steps are configured."""
        return bool(self.outages_s or self.delay_steps_s)

    def stationary_loss_rate(self) -> float:
        """Long-run fraction of messages lost by the configured loss model.

        For Gilbert–Elliott: π_bad = p_gb / (p_gb + p_bg) and
        loss = (1 − π_bad)·loss_good + π_bad·loss_bad (π_bad = 0 if both transitions are 0,
        since the chain starts, and stays, good).

        Returns:
            The loss rate in [0, 1].
        """
        if self.loss == "none":
            return 0.0
        if self.loss == "bernoulli":
            return self.loss_prob
        p_gb = self.ge_p_good_to_bad
        p_bg = self.ge_p_bad_to_good
        pi_bad = p_gb / (p_gb + p_bg) if p_gb + p_bg > 0.0 else 0.0
        return (1.0 - pi_bad) * self.ge_loss_in_good + pi_bad * self.ge_loss_in_bad


class Impairment:
    """Decides, for each message sent on one direction, whether it is lost and when it arrives.

    Two time bases, chosen at construction:

    - lockstep (``tick_period_s`` given): ``now`` is the integer tick; a message sent at tick
      k with a delay of d ticks is due at tick k + d, with d >= 1;
    - real time (``tick_period_s`` None): ``now`` is seconds on a monotonic clock
      (``time.monotonic()``); a message is due ``delay`` seconds after it was pushed.

    The generator is split (``rng.spawn(2)``) into a loss stream and a delay stream, so the
    delays drawn do not depend on the loss settings; a delay is drawn for every message, lost
    or not. The same seed and the same calls give the same losses and delivery times.

    Scheduled outages and delay steps (:attr:`ImpairmentConfig.outages_s`, ``delay_steps_s``)
    run on session time, which starts at :meth:`start_session` (the ports call it when the
    first message from the peer arrives); a message lost to an outage still takes its loss and
    delay draws, so a schedule does not shift the random streams.

    Not thread-safe.
    """

    def __init__(
        self,
        config: ImpairmentConfig,
        rng: np.random.Generator,
        *,
        tick_period_s: float | None = None,
        capacity: int = DEFAULT_CAPACITY,
    ) -> None:
        """Create an impairment.

        Args:
            config: delay, jitter and loss settings.
            rng: random generator; consumed (spawned from) here.
            tick_period_s: control period [s] for the lockstep time base; None for real time.
            capacity: largest number of messages in flight; more are counted as overflowed and
                lost.

        Raises:
            ConfigError: if ``tick_period_s`` or ``capacity`` is out of range.
        """
        if tick_period_s is not None:
            check_number("Impairment.tick_period_s", tick_period_s, gt=0.0, le=10.0)
        check_number("Impairment.capacity", capacity, ge=1, le=10_000_000, integer=True)
        if not isinstance(rng, np.random.Generator):
            raise ConfigError(f"Impairment rng={rng!r} is not a numpy.random.Generator")
        self._config = config
        self._tick_period_s = tick_period_s
        self._capacity = capacity
        self._loss_rng, self._delay_rng = rng.spawn(2)
        self._bad_state = False
        self._last_due: float = -math.inf
        self._counter = 0
        self._heap: list[tuple[float, int, bytes]] = []
        # Without jitter every delay is the same and without loss nothing is drawn: skip the
        # draw calls (the random streams are the same either way).
        self._scheduled = config.scheduled
        fixed = config.jitter_s == 0.0 and not self._scheduled
        self._fixed_delay = self._draw_delay(config.delay_s) if fixed else None
        self._lossless = config.loss == "none"
        self._preserve_order = config.preserve_order
        self._pushed = 0
        self._lost = 0
        self._cut = 0
        self._overflowed = 0
        self._session_origin: float | None = None
        self._outage_starts = [start for start, _ in config.outages_s]
        self._outage_ends = [end for _, end in config.outages_s]
        self._step_times = [at for at, _ in config.delay_steps_s]
        self._step_delays = [delay for _, delay in config.delay_steps_s]

    @property
    def config(self) -> ImpairmentConfig:
        """The configuration of this impairment."""
        return self._config

    @property
    def lockstep(self) -> bool:
        """True for the lockstep (tick) time base, False for real time."""
        return self._tick_period_s is not None

    @property
    def in_flight(self) -> int:
        """Messages pushed, not lost and not yet popped."""
        return len(self._heap)

    @property
    def pushed(self) -> int:
        """Messages pushed so far."""
        return self._pushed

    @property
    def lost(self) -> int:
        """Messages lost so far by the loss model and the scheduled outages (not overflows)."""
        return self._lost

    @property
    def cut(self) -> int:
        """Of :attr:`lost`, the messages lost to scheduled outages."""
        return self._cut

    @property
    def session_origin(self) -> float | None:
        """The ``now`` (tick or [s]) at which session time started; None before."""
        return self._session_origin

    def start_session(self, now: float) -> None:
        """Start session time at ``now`` (tick or monotonic [s]) if it has not started yet.

        The schedules of the config (outages, delay steps) count from here. Idempotent: only
        the first call counts.
        """
        if self._session_origin is None:
            self._session_origin = now

    def session_time_s(self, now: float) -> float | None:
        """Session time at ``now`` [s]; None before :meth:`start_session`."""
        origin = self._session_origin
        if origin is None:
            return None
        elapsed = now - origin
        return elapsed * self._tick_period_s if self._tick_period_s is not None else elapsed

    @property
    def overflowed(self) -> int:
        """Messages refused because ``capacity`` messages were already in flight."""
        return self._overflowed

    def next_due(self) -> float | None:
        """Delivery time of the next message in flight (tick or [s]); None if none."""
        return self._heap[0][0] if self._heap else None

    def push(self, payload: bytes, now: float) -> bool:
        """Send one message into the impaired channel.

        Args:
            payload: the encoded message.
            now: current tick (lockstep) or monotonic time [s] (real time).

        Returns:
            True if the message will be delivered, False if it was lost (or overflowed).
        """
        if len(self._heap) >= self._capacity:
            self._pushed += 1
            self._draw_delay(self._config.delay_s)
            self._draw_lost()
            self._overflowed += 1
            return False
        due = self.schedule(now)
        if due is None:
            return False
        heapq.heappush(self._heap, (due, self._counter, payload))
        self._counter += 1
        return True

    def schedule(self, now: float) -> float | None:
        """Decide the fate of one message sent at ``now`` without holding it.

        :meth:`push` is ``schedule`` plus holding the payload until :meth:`pop_due`; a
        lockstep link across processes calls ``schedule`` and sends the due tick with the
        payload instead, so the receiver can hold it. The random draws are the same.

        Args:
            now: current tick (lockstep) or monotonic time [s] (real time).

        Returns:
            The delivery time (tick or [s]), or None if the message is lost.
        """
        self._pushed += 1
        cut = False
        if self._scheduled:
            t_s = self.session_time_s(now)
            delay = self._draw_delay(self._delay_at(t_s))
            cut = t_s is not None and self._in_outage(t_s)
        elif self._fixed_delay is None:
            delay = self._draw_delay(self._config.delay_s)
        else:
            delay = self._fixed_delay
        lost = not self._lossless and self._draw_lost()
        if lost or cut:
            self._lost += 1
            self._cut += cut
            return None
        due = now + delay
        if self._preserve_order and due < self._last_due:
            due = self._last_due
        self._last_due = due
        return due

    def min_delay_ticks(self) -> int:
        """The smallest delay a message can have in lockstep, in ticks (>= 1).

        Raises:
            ConfigError: on a real-time impairment.
        """
        if self._tick_period_s is None:
            raise ConfigError("min_delay_ticks needs a lockstep impairment (tick_period_s)")
        config = self._config
        if config.jitter_s > 0.0 and config.jitter_distribution == "normal":
            return 1
        smallest_s = min([config.delay_s, *self._step_delays])
        low_s = max(smallest_s - config.jitter_s, 0.0)
        # round() in _draw_delay rounds half to even; floor(x + 0.5) - 1 is a safe lower bound
        # for any rounding of values >= low_s.
        return max(1, math.floor(low_s / self._tick_period_s + 0.5) - 1)

    def pop_due(self, now: float) -> list[bytes]:
        """Take every message due at or before ``now``.

        Args:
            now: current tick (lockstep) or monotonic time [s] (real time).

        Returns:
            The payloads in delivery order (ties in send order); empty if none is due.
        """
        heap = self._heap
        due: list[bytes] = []
        while heap and heap[0][0] <= now:
            due.append(heapq.heappop(heap)[2])
        return due

    def _delay_at(self, t_s: float | None) -> float:
        """The fixed delay in force at session time ``t_s`` [s] (None: not started)."""
        if t_s is None or not self._step_times:
            return self._config.delay_s
        i = bisect.bisect_right(self._step_times, t_s)
        return self._step_delays[i - 1] if i else self._config.delay_s

    def _in_outage(self, t_s: float) -> bool:
        """Whether session time ``t_s`` [s] falls in a scheduled outage ``[start, end)``."""
        i = bisect.bisect_right(self._outage_starts, t_s)
        return i > 0 and t_s < self._outage_ends[i - 1]

    def _draw_delay(self, delay_s: float) -> float:
        """One delay around ``delay_s`` [s]: whole ticks >= 1 in lockstep, [s] >= 0 in real time."""
        config = self._config
        if config.jitter_s > 0.0:
            if config.jitter_distribution == "uniform":
                delay_s += float(self._delay_rng.uniform(-config.jitter_s, config.jitter_s))
            else:
                delay_s += float(self._delay_rng.normal(0.0, config.jitter_s))
        delay_s = max(delay_s, 0.0)
        if self._tick_period_s is None:
            return delay_s
        return max(1, round(delay_s / self._tick_period_s))

    def _draw_lost(self) -> bool:
        """Whether the next message is lost; advances the Gilbert–Elliott chain."""
        config = self._config
        if config.loss == "none":
            return False
        if config.loss == "bernoulli":
            return bool(self._loss_rng.random() < config.loss_prob)
        # Gilbert–Elliott: lose with the current state's probability, then move.
        draws = self._loss_rng.random(2)
        if self._bad_state:
            lost = bool(draws[0] < config.ge_loss_in_bad)
            if draws[1] < config.ge_p_bad_to_good:
                self._bad_state = False
        else:
            lost = bool(draws[0] < config.ge_loss_in_good)
            if draws[1] < config.ge_p_good_to_bad:
                self._bad_state = True
        return lost
