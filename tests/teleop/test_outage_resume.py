"""A scheduled link cut in lockstep: the watchdog holds, the same master comes back, no jump."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from telerehab.config.master import MasterConfig
from telerehab.config.slave import SlaveConfig
from telerehab.session import run_pair
from telerehab.teleoperator.build import build_operator

DT_S = 0.001
CUT_S = (4.5, 5.3)  # session time of the cut, both ways: participant 1 opening fast


def _cut(cfg, resume_speed_m_s: float | None = None):  # type: ignore[no-untyped-def]
    link = dataclasses.replace(
        cfg.link, impairment=dataclasses.replace(cfg.link.impairment, outages_s=(CUT_S,))
    )
    cfg = dataclasses.replace(cfg, link=link)
    if resume_speed_m_s is not None:
        controller = dataclasses.replace(cfg.controller, tmkt_resume_speed_m_s=resume_speed_m_s)
        cfg = dataclasses.replace(cfg, controller=controller)
    return cfg


def _run(resume_speed_m_s: float):  # type: ignore[no-untyped-def]
    mcfg = _cut(MasterConfig())
    scfg = _cut(SlaveConfig(), resume_speed_m_s)
    return run_pair(mcfg, scfg, build_operator(mcfg, participant=1), 10.0, "lockstep")


@pytest.fixture(scope="module")
def caught_up():  # type: ignore[no-untyped-def]
    return _run(0.03)


def test_the_cut_holds_the_slave_after_the_watchdog_timeout(caught_up) -> None:  # type: ignore[no-untyped-def]  # noqa: E501
    s = caught_up.slave.table
    accepted, hold, t = s.column("accepted"), s.column("hold"), s.column("time_s")
    rises = np.flatnonzero(np.diff(accepted) > 0) + 1
    gaps = np.diff(rises)
    i = int(np.argmax(gaps))
    last, back = rises[i], rises[i + 1]
    assert gaps[i] == pytest.approx(800, abs=2)  # the 800 ms cut, in ticks
    held = last + int(np.argmax(hold[last:] == 1.0))
    assert 50 <= held - last <= 51  # the 50 ms watchdog (float deadlines: 50 or 51 ticks)
    assert hold[held:back].min() == 1.0
    engaged = back + int(np.argmax(hold[back:] == 0.0))
    assert engaged - back <= 1
    assert caught_up.slave.holds == 1
    assert t[engaged] > t[held]


def _lag_m(run) -> tuple[np.ndarray, int]:  # type: ignore[no-untyped-def]
    """The slave behind the master's position as first mapped [m]; the re-engagement's row."""
    s = run.slave.table
    s_ref, cmd, hold = s.column("s_ref_m"), s.column("cmd_position_m"), s.column("hold")
    first = int(np.argmax(hold == 0.0))
    cut = int(np.argmax(hold[first:] == 1.0)) + first
    back = int(np.argmax(hold[cut:] == 0.0)) + cut
    return cmd + (s_ref[first] - cmd[first]) - s_ref, back


def test_the_same_master_is_caught_up_without_a_jump(caught_up) -> None:  # type: ignore[no-untyped-def]  # noqa: E501
    s = caught_up.slave.table
    s_ref, sd_ref = s.column("s_ref_m"), s.column("sd_ref_m_s")
    lag, back = _lag_m(caught_up)
    assert lag[back] > 0.05  # the master moved on during the 800 ms cut
    around = slice(back - 5, back + 500)
    assert np.abs(np.diff(s_ref[around])).max() <= 0.3 * DT_S * 1.01  # no position jump
    assert np.abs(np.diff(sd_ref[around])).max() <= 3.0 * DT_S * 1.01  # no speed jump
    # The slave closes the gap to the master's mapping, at most 30 mm/s faster than it moves.
    assert lag[back + 2500] < lag[back] - 0.04
    catch_up_m_s = -np.diff(lag[back : back + 2500]) / DT_S
    assert np.convolve(catch_up_m_s, np.ones(50) / 50, "valid").max() <= 0.03 * 1.1
    assert s.column("drawer_m").max() >= 0.24  # so the demonstration finishes
    assert np.abs(s.column("force_n")).max() < 60.0


def test_without_catch_up_the_motion_in_the_cut_is_dropped(caught_up) -> None:  # type: ignore[no-untyped-def]  # noqa: E501
    run = _run(0.0)
    lag, back = _lag_m(run)
    same, back_same = _lag_m(caught_up)
    assert back == back_same and lag[back] == pytest.approx(same[back], abs=1e-9)
    assert abs(lag[back + 2500] - lag[back]) < 0.005  # re-anchored: the lag stays
    # and with the handle at its stop, the drawer never opens fully.
    assert run.slave.table.column("drawer_m").max() < 0.24
