"""A TMKT demonstration is as smooth as the therapist's motion (issue 17, docs/tmkt_ripple.md)."""

import dataclasses

import numpy as np
import pytest

from telerehab.config.master import MasterConfig
from telerehab.config.slave import SlaveConfig
from telerehab.experiments.demonstrations import TMKT_COLUMNS, run_tmkt_trial
from telerehab.experiments.ripple import velocity_ripple_m_s
from telerehab.teleoperator.build import build_therapist


def _tmkt_demo(**controller: object) -> dict[str, np.ndarray]:
    """Participant 1, trial 0 of seed 0 at 0 ms delay, the drawer's friction on (default)."""
    master, slave = MasterConfig(seed=0), SlaveConfig(seed=0)
    slave = dataclasses.replace(
        slave, controller=dataclasses.replace(slave.controller, **controller)  # type: ignore[arg-type]
    )
    assert slave.drawer.coulomb_friction_n > 0.0 and master.link.impairment.delay_s == 0.0
    rows: list[tuple[float, ...]] = []
    run_tmkt_trial(master, slave, build_therapist(master, participant=1, trial=0), 10.0,
                   rows.append)
    return dict(zip(TMKT_COLUMNS, np.array(rows).T, strict=True))


@pytest.fixture(scope="module")
def default_demo() -> dict[str, np.ndarray]:
    return _tmkt_demo()


def test_a_tmkt_demonstration_at_0_ms_is_smooth_and_opens_the_drawer(
    default_demo: dict[str, np.ndarray],
) -> None:
    assert velocity_ripple_m_s(default_demo["sd_m_s"], 1e-3) <= 1e-3
    assert default_demo["drawer_m"].max() >= 0.240
    assert np.abs(default_demo["force_n"]).max() < SlaveConfig().safety.max_force_n


def test_the_master_velocity_unfiltered_brings_the_ripple_back() -> None:
    # tmkt_master_filter_hz = 0 is the behaviour before issue 17, bit for bit: 2.6 mm/s here.
    old = _tmkt_demo(tmkt_master_filter_hz=0.0)
    assert velocity_ripple_m_s(old["sd_m_s"], 1e-3) > 2e-3
