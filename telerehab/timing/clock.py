"""The two clocks of every control loop: real time with absolute deadlines, and lockstep ticks."""

from __future__ import annotations

import abc
import bisect
import ctypes
import logging
import math
import os
import sys
import time
from dataclasses import dataclass
from typing import Final, Literal

import numpy as np

from telerehab.errors import ConfigError

ClockMode = Literal["realtime", "lockstep"]
CLOCK_MODES: Final[tuple[ClockMode, ...]] = ("realtime", "lockstep")

_SPIN_S: Final = 0.0002
"""The last part of a real-time wait is spent yielding in a loop, not sleeping: Linux's sleep
wakes 50–100 µs late, which alone would eat the 0.5 ms lateness budget under load."""
_LATENESS_BUCKETS: Final = 4096
_PR_SET_TIMERSLACK: Final = 29  # <linux/prctl.h>
_NICE_REALTIME: Final = -10

_LOG = logging.getLogger(__name__)


def prepare_realtime_thread() -> list[str]:
    """Best-effort tuning of the calling thread for a 1 kHz loop; returns what was applied.

    - timer slack cut to 1 ns (Linux ``prctl``): a sleep then ends within a few µs of its
      deadline instead of up to 50 µs after it;
    - CPU priority raised to nice -10 when the process may (root or CAP_SYS_NICE), so other
      work on the host does not preempt the control loop as easily. SCHED_FIFO is not used: the
      loop's final spin would then starve Zenoh's own threads on a two-core host.

    Neither is needed for correctness; what could not be applied is logged and skipped.
    """
    applied: list[str] = []
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            if libc.prctl(_PR_SET_TIMERSLACK, 1, 0, 0, 0) == 0:
                applied.append("timer slack 1 ns")
        except OSError as exc:  # pragma: no cover - libc always loads on Linux
            _LOG.info("timer slack unchanged: %s", exc)
    try:
        current = os.getpriority(os.PRIO_PROCESS, 0)
        if current > _NICE_REALTIME:
            os.setpriority(os.PRIO_PROCESS, 0, _NICE_REALTIME)
        applied.append(f"nice {_NICE_REALTIME}")
    except (OSError, AttributeError) as exc:
        _LOG.info("priority unchanged (%s)", exc)
    return applied


@dataclass(frozen=True, slots=True)
class TimingStats:
    """How well a loop kept its clock.

    Attributes:
        ticks: ticks run.
        period_s: the loop period [s].
        overruns: real-time ticks that started a whole period or more after their deadline
            (a deadline was missed and the loop had to catch up); always 0 in lockstep.
        on_time_pct: share of ticks that started within ``tolerance_s`` of their deadline [%].
        tolerance_s: the on-time tolerance [s].
        p50_late_ms: median lateness of tick starts [ms] (0 in lockstep).
        p99_late_ms: 99th percentile of the lateness [ms].
        max_late_ms: largest lateness [ms].
        wall_s: wall-clock time the loop ran [s].
        sim_s: simulated time covered, ticks × period [s].
        realtime_factor: sim_s / wall_s.
    """

    ticks: int
    period_s: float
    overruns: int
    on_time_pct: float
    tolerance_s: float
    p50_late_ms: float
    p99_late_ms: float
    max_late_ms: float
    wall_s: float
    sim_s: float
    realtime_factor: float

    def summary(self) -> str:
        """One line for the end of a run."""
        return (
            f"{self.ticks} ticks in {self.wall_s:.2f} s wall ({self.realtime_factor:.2f}x real "
            f"time), on time {self.on_time_pct:.2f} % (<= {self.tolerance_s * 1e3:.2f} ms late), "
            f"lateness p50 {self.p50_late_ms:.3f} / p99 {self.p99_late_ms:.3f} / "
            f"max {self.max_late_ms:.3f} ms, overruns {self.overruns}"
        )


class LoopClock(abc.ABC):
    """Paces a loop: ``wait(k)`` returns when tick k may start; the same loop code for both clocks.

    Args:
        period_s: the loop period [s].
        tolerance_s: lateness still counted as on time [s].
    """

    def __init__(self, period_s: float, tolerance_s: float = 0.0005) -> None:
        if not (math.isfinite(period_s) and 0.0 < period_s <= 1.0):
            raise ConfigError(f"clock period_s={period_s!r} is invalid; allowed: (0, 1] s")
        if not (math.isfinite(tolerance_s) and 0.0 <= tolerance_s <= period_s):
            raise ConfigError(
                f"clock tolerance_s={tolerance_s!r} is invalid; allowed: [0, period_s]"
            )
        self.period_s = period_s
        self.tolerance_s = tolerance_s
        self._ticks = 0
        self._wall_start_s = time.perf_counter()

    @property
    def ticks(self) -> int:
        """Ticks waited for so far."""
        return self._ticks

    @abc.abstractmethod
    def wait(self, tick: int) -> float:
        """Block until tick ``tick`` may start.

        Args:
            tick: the tick about to run (0, 1, 2, ...).

        Returns:
            The time base's "now" for this tick: the scheduled monotonic time [s] in real time,
            ``tick × period_s`` in lockstep.
        """

    @abc.abstractmethod
    def stats(self) -> TimingStats:
        """The timing figures so far."""


class LockstepClock(LoopClock):
    """Simulated time: every tick may start at once; the loop runs as fast as it can."""

    def wait(self, tick: int) -> float:
        """See :meth:`LoopClock.wait`; never blocks."""
        if self._ticks == 0:
            self._wall_start_s = time.perf_counter()
        self._ticks += 1
        return tick * self.period_s

    def stats(self) -> TimingStats:
        """See :meth:`LoopClock.stats`."""
        wall_s = max(time.perf_counter() - self._wall_start_s, 1e-9)
        sim_s = self._ticks * self.period_s
        return TimingStats(
            ticks=self._ticks,
            period_s=self.period_s,
            overruns=0,
            on_time_pct=100.0,
            tolerance_s=self.tolerance_s,
            p50_late_ms=0.0,
            p99_late_ms=0.0,
            max_late_ms=0.0,
            wall_s=wall_s,
            sim_s=sim_s,
            realtime_factor=sim_s / wall_s,
        )


class RealtimeClock(LoopClock):
    """Wall-clock pacing with absolute deadlines: tick k is due at start + k × period.

    A late tick is not absorbed: the next deadline stays where it was, so the loop catches up
    and the lateness of every tick start is kept (as a histogram of 10 µs bins up to 41 ms, plus
    the exact maximum) for the end-of-run figures.
    """

    def __init__(self, period_s: float, tolerance_s: float = 0.0005) -> None:
        super().__init__(period_s, tolerance_s)
        self._start_s: float | None = None
        self._hist = np.zeros(_LATENESS_BUCKETS + 1, dtype=np.int64)
        self._bin_s = 1e-5
        self._max_late_s = 0.0
        self._on_time = 0
        self._overruns = 0

    @property
    def start_s(self) -> float:
        """Monotonic time of tick 0 [s] (set by the first :meth:`wait`)."""
        return self._start_s if self._start_s is not None else time.monotonic()

    def wait(self, tick: int) -> float:
        """See :meth:`LoopClock.wait`: sleeps, then yields, until the deadline of ``tick``."""
        now = time.monotonic()
        if self._start_s is None:
            self._start_s = now
            self._wall_start_s = time.perf_counter()
        deadline = self._start_s + tick * self.period_s
        remaining = deadline - now
        if remaining > _SPIN_S:
            time.sleep(remaining - _SPIN_S)
        while True:
            now = time.monotonic()
            if now >= deadline:
                break
            time.sleep(0)
        late = now - deadline
        self._ticks += 1
        if late <= self.tolerance_s:
            self._on_time += 1
        if late >= self.period_s:
            self._overruns += 1
        self._max_late_s = max(self._max_late_s, late)
        self._hist[min(int(late / self._bin_s), _LATENESS_BUCKETS)] += 1
        return deadline

    def stats(self) -> TimingStats:
        """See :meth:`LoopClock.stats`."""
        wall_s = max(time.perf_counter() - self._wall_start_s, 1e-9)
        n = self._ticks
        sim_s = n * self.period_s
        return TimingStats(
            ticks=n,
            period_s=self.period_s,
            overruns=self._overruns,
            on_time_pct=100.0 * self._on_time / n if n else 100.0,
            tolerance_s=self.tolerance_s,
            p50_late_ms=self._quantile_ms(0.5),
            p99_late_ms=self._quantile_ms(0.99),
            max_late_ms=self._max_late_s * 1e3,
            wall_s=wall_s,
            sim_s=sim_s,
            realtime_factor=sim_s / wall_s,
        )

    def _quantile_ms(self, q: float) -> float:
        """Upper edge of the histogram bin holding quantile ``q`` [ms]."""
        n = int(self._hist.sum())
        if n == 0:
            return 0.0
        index = int(np.searchsorted(np.cumsum(self._hist), math.ceil(q * n)))
        if index >= _LATENESS_BUCKETS:
            return self._max_late_s * 1e3
        return (index + 1) * self._bin_s * 1e3


WALL_JUMP_MAX_S: Final = 86400.0
"""Largest single wall-clock jump a test schedule may ask for [s]."""


class WallClock:
    """This process's wall clock [ns since the Unix epoch], with jumps on a schedule for tests.

    Loops and watchdogs never read it: they run on the monotonic clock (:class:`LoopClock`);
    the wall clock only stamps messages and recorded rows (``wall_ns``, ``wall_time_s``). A
    schedule of jumps stands in for a host whose clock is stepped (NTP, an operator) during a
    session: from session time ``at_s`` on, the clock reads ``jump_s`` more than before
    (jumps add up). Session time starts at :meth:`start_session` (the slave calls it when it
    first engages a master).

    Args:
        steps_s: ``(at_s, jump_s)`` pairs, ``at_s`` strictly increasing in [0, 86400] s,
            ``|jump_s|`` <= 86400 s; empty: the system clock as is.

    Raises:
        ConfigError: a step is malformed or out of range.
    """

    def __init__(self, steps_s: tuple[tuple[float, float], ...] = ()) -> None:
        check_wall_clock_steps(steps_s)
        self._times_s = [at for at, _ in steps_s]
        offsets_ns = []
        total_s = 0.0
        for _, jump_s in steps_s:
            total_s += jump_s
            offsets_ns.append(round(total_s * 1e9))
        self._offsets_ns = offsets_ns
        self._origin_s: float | None = None

    @property
    def stepped(self) -> bool:
        """Whether jumps are scheduled."""
        return bool(self._times_s)

    def start_session(self, now_s: float) -> None:
        """Start session time at the loop's ``now_s`` [s]; only the first call counts."""
        if self._origin_s is None:
            self._origin_s = now_s

    def offset_ns(self, now_s: float) -> int:
        """The scheduled offset at the loop's ``now_s`` [ns] (0 before the session starts)."""
        if self._origin_s is None or not self._times_s:
            return 0
        i = bisect.bisect_right(self._times_s, now_s - self._origin_s)
        return self._offsets_ns[i - 1] if i else 0

    def now_ns(self, now_s: float) -> int:
        """The wall clock [ns since the epoch] at the loop's ``now_s`` [s], jumps included."""
        return time.time_ns() + self.offset_ns(now_s)


def check_wall_clock_steps(steps_s: object) -> None:
    """Check a wall-clock jump schedule (see :class:`WallClock`).

    Raises:
        ConfigError: naming the step, its value and what is allowed.
    """
    if type(steps_s) is not tuple or not all(
        type(step) is tuple and len(step) == 2 for step in steps_s
    ):
        raise ConfigError(
            f"wall_clock_steps_s = {steps_s!r}: allowed: a list of [at_s, jump_s] pairs"
        )
    previous_s = -math.inf
    for i, (at_s, jump_s) in enumerate(steps_s):
        for value, what in ((at_s, "at_s"), (jump_s, "jump_s")):
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ConfigError(f"wall_clock_steps_s[{i}] {what} = {value!r}: not a number")
        if not (math.isfinite(at_s) and 0.0 <= at_s <= WALL_JUMP_MAX_S and at_s > previous_s):
            raise ConfigError(
                f"wall_clock_steps_s[{i}] at_s = {at_s!r}: allowed: in [0, {WALL_JUMP_MAX_S}] "
                f"s and after the previous step ({previous_s})"
            )
        if not (math.isfinite(jump_s) and abs(jump_s) <= WALL_JUMP_MAX_S):
            raise ConfigError(
                f"wall_clock_steps_s[{i}] jump_s = {jump_s!r}: allowed: |jump| <= "
                f"{WALL_JUMP_MAX_S} s"
            )
        previous_s = at_s


def make_clock(mode: ClockMode, period_s: float, tolerance_s: float = 0.0005) -> LoopClock:
    """The clock of a mode.

    Args:
        mode: ``"realtime"`` or ``"lockstep"``.
        period_s: loop period [s].
        tolerance_s: lateness still on time [s].

    Returns:
        The clock.

    Raises:
        ConfigError: if the mode is unknown.
    """
    if mode == "realtime":
        return RealtimeClock(period_s, tolerance_s)
    if mode == "lockstep":
        return LockstepClock(period_s, tolerance_s)
    raise ConfigError(f"clock mode={mode!r} is invalid; allowed: {CLOCK_MODES}")
