"""run_units: results in the units' order for any number of workers; errors reach the caller."""

from __future__ import annotations

import math

import pytest

from telerehab.errors import ConfigError
from telerehab.experiments.parallel import run_units, usable_cpus


@pytest.mark.parametrize("jobs", [1, 2])
def test_results_come_back_in_the_units_order(jobs: int) -> None:
    seen: list[tuple[int, int]] = []
    units = [5, 3, 7, 1, 4]
    results = run_units(math.factorial, units, jobs, lambda i, r: seen.append((i, r)))
    assert results == [120, 6, 5040, 1, 24]
    assert sorted(seen) == sorted(enumerate(results))


def test_a_units_exception_reaches_the_caller() -> None:
    with pytest.raises(ValueError, match="math domain error"):
        run_units(math.sqrt, [4.0, -1.0, 9.0], 2)


@pytest.mark.parametrize("jobs", [0, -1, 1.5, True])
def test_jobs_must_be_a_whole_number_of_at_least_one(jobs: object) -> None:
    with pytest.raises(ConfigError, match="jobs"):
        run_units(math.factorial, [1], jobs)  # type: ignore[arg-type]


def test_usable_cpus_is_at_least_one() -> None:
    assert usable_cpus() >= 1
