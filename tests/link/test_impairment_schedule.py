"""Scheduled outages and delay steps of the impairment (the faults of `experiment faults`)."""

from __future__ import annotations

import numpy as np
import pytest

from telerehab.config.loader import from_mapping
from telerehab.config.slave import SlaveConfig
from telerehab.errors import ConfigError
from telerehab.link.impairment import Impairment, ImpairmentConfig

TICK_S = 0.001


def test_an_outage_cuts_exactly_its_window_of_session_time() -> None:
    cfg = ImpairmentConfig(outages_s=((0.010, 0.020), (0.030, 0.031)))
    impairment = Impairment(cfg, np.random.default_rng(1), tick_period_s=TICK_S)
    # Before the session starts (no message from the peer yet) nothing is cut.
    lost_before = [impairment.schedule(tick) is None for tick in range(0, 50)]
    assert not any(lost_before)
    impairment.start_session(100)
    impairment.start_session(105)  # only the first call counts
    assert impairment.session_origin == 100
    fates = {tick: impairment.schedule(tick) for tick in range(100, 160)}
    cut = sorted(tick for tick, due in fates.items() if due is None)
    assert cut == [*range(110, 120), 130]
    assert impairment.cut == 11
    assert impairment.lost == 11
    assert fates[109] == 110 and fates[120] == 121  # the rest keeps its one-tick delay


def test_delay_steps_change_the_delay_at_their_session_times_in_real_time() -> None:
    cfg = ImpairmentConfig(delay_s=0.0, delay_steps_s=((1.0, 0.1), (2.0, 0.0)))
    impairment = Impairment(cfg, np.random.default_rng(2))
    assert impairment.schedule(49.0) == pytest.approx(49.0)  # session not started: base delay
    impairment.start_session(50.0)
    assert impairment.session_time_s(50.25) == pytest.approx(0.25)
    assert impairment.schedule(50.5) == pytest.approx(50.5)
    assert impairment.schedule(51.2) == pytest.approx(51.3)
    assert impairment.schedule(51.95) == pytest.approx(52.05)
    # The step back to 0 keeps the order (like TCP): what follows waits behind the queue.
    assert impairment.schedule(52.0) == pytest.approx(52.05)
    assert impairment.schedule(52.2) == pytest.approx(52.2)


def test_a_schedule_does_not_shift_the_random_streams() -> None:
    base = ImpairmentConfig(
        delay_s=0.01, jitter_s=0.004, loss="gilbert_elliott", ge_p_good_to_bad=0.05,
        ge_p_bad_to_good=0.3, preserve_order=False,
    )
    cut = ImpairmentConfig(
        delay_s=0.01, jitter_s=0.004, loss="gilbert_elliott", ge_p_good_to_bad=0.05,
        ge_p_bad_to_good=0.3, preserve_order=False, outages_s=((0.1, 0.2),),
    )
    plain = Impairment(base, np.random.default_rng(3), tick_period_s=TICK_S)
    scheduled = Impairment(cut, np.random.default_rng(3), tick_period_s=TICK_S)
    plain.start_session(0)
    scheduled.start_session(0)
    a = [plain.schedule(t) for t in range(400)]
    b = [scheduled.schedule(t) for t in range(400)]
    assert all(y is None for y in b[100:200])
    assert a[:100] == b[:100] and a[200:] == b[200:]
    assert any(x is None for x in a[200:])  # the loss model still acts outside the outage


def test_lockstep_lookahead_takes_the_smallest_scheduled_delay() -> None:
    cfg = ImpairmentConfig(delay_s=0.02, delay_steps_s=((1.0, 0.005),))
    assert Impairment(cfg, np.random.default_rng(0), tick_period_s=TICK_S).min_delay_ticks() == 4
    plain = ImpairmentConfig(delay_s=0.02)
    assert Impairment(plain, np.random.default_rng(0), tick_period_s=TICK_S).min_delay_ticks() == 19


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"outages_s": ((0.2, 0.1),)}, "outages_s[0]"),
        ({"outages_s": ((0.0, 0.3), (0.2, 0.4))}, "not overlapping"),
        ({"outages_s": ((-1.0, 0.3),)}, "outages_s[0][0]"),
        ({"delay_steps_s": ((1.0, 0.1), (1.0, 0.2))}, "strictly increasing"),
        ({"delay_steps_s": ((1.0, 11.0),)}, "delay_steps_s[0][1]"),
        ({"delay_steps_s": ((1.0,),)}, "delay_steps_s[0] = .*: must have exactly 2"),
    ],
)
def test_bad_schedules_are_refused_with_the_field(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(ConfigError, match=message.replace("[", r"\[").replace("]", r"\]")):
        ImpairmentConfig(**kwargs)  # type: ignore[arg-type]


def test_schedules_load_from_toml_tables() -> None:
    data = {
        "link": {
            "impairment": {
                "outages_s": [[3.0, 3.2], [3.5, 3.7]],
                "delay_steps_s": [[2.0, 0.1], [4.0, 0]],
            }
        }
    }
    cfg = from_mapping(SlaveConfig, data, "slave.toml")
    assert cfg.link.impairment.outages_s == ((3.0, 3.2), (3.5, 3.7))
    assert cfg.link.impairment.delay_steps_s == ((2.0, 0.1), (4.0, 0.0))
    with pytest.raises(ConfigError, match=r"slave.toml: link.impairment.*outages_s\[1\]"):
        from_mapping(
            SlaveConfig, {"link": {"impairment": {"outages_s": [[3, 4], [3.5, 5]]}}}, "slave.toml"
        )
