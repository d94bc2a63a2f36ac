"""Independent experiment units run in worker processes, results returned in submission order."""

from __future__ import annotations

import logging
import multiprocessing
import os
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from typing import TypeVar

from telerehab.errors import ConfigError

T = TypeVar("T")
R = TypeVar("R")


def usable_cpus() -> int:
    """CPUs this process may run on (its affinity mask), at least 1."""
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except AttributeError:  # not on Linux
        return max(os.cpu_count() or 1, 1)


def check_jobs(jobs: int) -> int:
    """``jobs`` if it is a whole number ≥ 1.

    Raises:
        ConfigError: otherwise, naming the value.
    """
    if type(jobs) is not int or jobs < 1:
        raise ConfigError(f"jobs = {jobs!r}: must be a whole number >= 1")
    return jobs


def _init_worker(level: int) -> None:
    # A spawned worker starts with no logging set up: give it the parent's level, so that what
    # the parent would have printed (warnings of the safety layer, say) is printed, no more.
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")


def run_units(
    fn: Callable[[T], R],
    units: Sequence[T],
    jobs: int,
    on_done: Callable[[int, R], None] | None = None,
) -> list[R]:
    """``[fn(u) for u in units]``, in up to ``jobs`` worker processes.

    Each unit must depend on its own arguments only (its seeds among them), never on what ran
    before it in the same process: then the results are the same for any ``jobs``. Workers are
    started with ``spawn`` (nothing of the parent's threads, Zenoh or Rerun state is copied).
    ``fn`` and the units must be picklable (``fn`` a module-level function).

    Args:
        fn: the work of one unit.
        units: the units' arguments.
        jobs: worker processes at most (1: in this process, in order, no workers).
        on_done: called in this process as each unit finishes, with its index and result
            (in completion order when ``jobs`` > 1).

    Returns:
        The results, in the order of ``units``.

    Raises:
        ConfigError: ``jobs`` is not a whole number ≥ 1.
        Exception: the first exception a unit raised (the others are cancelled).
    """
    check_jobs(jobs)
    if jobs == 1 or len(units) <= 1:
        results = []
        for index, unit in enumerate(units):
            result = fn(unit)
            if on_done is not None:
                on_done(index, result)
            results.append(result)
        return results
    done: dict[int, R] = {}
    context = multiprocessing.get_context("spawn")
    level = logging.getLogger().getEffectiveLevel()
    pool = ProcessPoolExecutor(
        max_workers=min(jobs, len(units)), mp_context=context,
        initializer=_init_worker, initargs=(level,),
    )
    try:
        futures: dict[Future[R], int] = {pool.submit(fn, unit): i for i, unit in enumerate(units)}
        for future in as_completed(futures):
            index = futures[future]
            done[index] = future.result()
            if on_done is not None:
                on_done(index, done[index])
    finally:
        # After a unit's exception (or Ctrl-C), the units not yet started are dropped rather
        # than run to the end; on success there are none left.
        pool.shutdown(wait=True, cancel_futures=True)
    return [done[i] for i in range(len(units))]
