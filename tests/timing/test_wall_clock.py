"""The wall-clock source with scheduled jumps (the clock-jump fault), and its config checks."""

from __future__ import annotations

import time

import pytest

from telerehab.config.link import ClockConfig
from telerehab.config.master import MasterConfig
from telerehab.errors import ConfigError
from telerehab.timing.clock import WallClock


def test_without_steps_it_is_the_system_clock() -> None:
    clock = WallClock()
    assert not clock.stepped
    clock.start_session(3.0)
    before = time.time_ns()
    now = clock.now_ns(1e6)
    assert before <= now <= time.time_ns()
    assert clock.offset_ns(1e6) == 0


def test_jumps_add_up_in_session_time() -> None:
    clock = WallClock(((3.0, 5.0), (6.0, -5.0), (7.0, -1.5)))
    assert clock.stepped
    assert clock.offset_ns(1000.0) == 0  # before the session starts: no jump yet
    clock.start_session(100.0)
    clock.start_session(200.0)  # only the first call counts
    assert clock.offset_ns(102.999) == 0
    assert clock.offset_ns(103.0) == 5_000_000_000
    assert clock.offset_ns(105.9) == 5_000_000_000
    assert clock.offset_ns(106.0) == 0
    assert clock.offset_ns(107.5) == -1_500_000_000
    jumped = clock.now_ns(104.0) - time.time_ns()
    assert 4.9e9 < jumped <= 5e9


@pytest.mark.parametrize(
    ("steps", "message"),
    [
        (((3.0, 5.0), (2.0, 1.0)), r"wall_clock_steps_s\[1\] at_s"),
        (((-1.0, 5.0),), r"wall_clock_steps_s\[0\] at_s"),
        (((1.0, float("nan")),), r"wall_clock_steps_s\[0\] jump_s"),
        (((1.0, 1e6),), r"jump_s = 1000000.0"),
        (((1.0, True),), "not a number"),
        (((1.0,),), "pairs"),
    ],
)
def test_bad_steps_are_refused(steps: object, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        WallClock(steps)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match=message):
        ClockConfig(wall_clock_steps_s=steps)  # type: ignore[arg-type]


def test_the_master_refuses_a_jump_schedule_it_would_ignore() -> None:
    with pytest.raises(ConfigError, match="clock.wall_clock_steps_s"):
        MasterConfig(clock=ClockConfig(wall_clock_steps_s=((1.0, 5.0),)))
    assert MasterConfig().clock.wall_clock_steps_s == ()
