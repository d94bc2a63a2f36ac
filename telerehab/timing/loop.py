"""The one loop shape: wait for the tick, take what the link delivered, step, send, end the tick."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

from telerehab.link.ports import LinkPort
from telerehab.timing.clock import LoopClock, TimingStats


class Side(Protocol):
    """One side's per-tick logic (master or slave).

    A side may also have a ``prepare()`` method: the loop calls it right after the tick's
    message went out, so that the next tick's input-independent work (the slave's kinematics)
    runs while the peer computes, not on the path the peer waits on.
    """

    def step(self, tick: int, now_s: float, received: list[bytes]) -> bytes:
        """Run one tick on what arrived; return the message to send."""
        ...


@dataclass(frozen=True, slots=True)
class SectionTimes:
    """Where a loop's wall time went, summed over the run [s].

    Attributes:
        wait_s: waiting for the deadline (real time) — idle time.
        link_in_s: taking what is due from the link (lockstep: includes waiting for the peer).
        step_s: the side's own work (physics, control, codec).
        link_out_s: sending and ending the tick.
    """

    wait_s: float
    link_in_s: float
    step_s: float
    link_out_s: float

    def summary(self) -> str:
        """One line."""
        return (
            f"sections: wait {self.wait_s:.2f} s, link in {self.link_in_s:.2f} s, "
            f"step {self.step_s:.2f} s, link out {self.link_out_s:.2f} s"
        )


@dataclass(frozen=True, slots=True)
class LoopResult:
    """How a loop ended.

    Attributes:
        ticks: ticks completed.
        stopped: True if a stop was requested before the planned end.
        timing: the clock's figures.
        sections: wall time per named section.
    """

    ticks: int
    stopped: bool
    timing: TimingStats
    sections: SectionTimes


def run_loop(
    side: Side,
    port: LinkPort,
    clock: LoopClock,
    n_ticks: int,
    stop: threading.Event | None = None,
    first_tick: int = 0,
) -> LoopResult:
    """Run ``side`` for ``n_ticks`` ticks on ``clock`` over ``port``.

    Args:
        side: the per-tick logic.
        port: the link.
        clock: real time or lockstep.
        n_ticks: ticks to run.
        stop: set it (e.g. from a signal handler) to end after the current tick.
        first_tick: tick number of the first tick.

    Returns:
        The result; the port is not closed (the caller owns it).
    """
    perf = time.perf_counter
    # A side may do the next tick's input-independent work once this tick's message is out
    # (the slave's kinematics), which takes it off the path the peer waits on.
    prepare: Callable[[], None] | None = getattr(side, "prepare", None)
    wait_s = link_in_s = step_s = link_out_s = 0.0
    done = 0
    stopped = False
    for tick in range(first_tick, first_tick + n_ticks):
        if stop is not None and stop.is_set():
            stopped = True
            break
        t0 = perf()
        now_s = clock.wait(tick)
        t1 = perf()
        received = port.begin(tick, now_s)
        t2 = perf()
        payload = side.step(tick, now_s, received)
        t3 = perf()
        port.send(payload, tick, now_s)
        port.end(tick, now_s)
        t4 = perf()
        if prepare is not None:
            prepare()
        wait_s += t1 - t0
        link_in_s += t2 - t1
        step_s += t3 - t2 + perf() - t4
        link_out_s += t4 - t3
        done += 1
    return LoopResult(
        ticks=done,
        stopped=stopped,
        timing=clock.stats(),
        sections=SectionTimes(wait_s, link_in_s, step_s, link_out_s),
    )
