"""The slave's session recorder: one episode per master stream, written off the control thread."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from telerehab.config.master import MasterConfig
from telerehab.config.slave import SlaveConfig
from telerehab.data import Dataset
from telerehab.errors import DatasetError
from telerehab.robot.columns import SLAVE_COLUMNS
from telerehab.robot.recording import RECORD_COLUMNS, SessionRecorder
from telerehab.robot.side import SlaveSide
from telerehab.session import run_pair
from telerehab.teleoperator.build import build_operator
from telerehab.teleoperator.side import MasterSide

DT_S = 0.001
N_COLUMNS = len(RECORD_COLUMNS)


class _Ticks:
    """Synthetic slave ticks: a row per call whose time column is the tick's time."""

    def __init__(self, recorder: SessionRecorder) -> None:
        self.recorder = recorder
        self.tick = 0

    def run(self, n: int, *, engaged: bool, epoch: int | None, age_s: float = 0.0) -> None:
        for k in range(n):
            row = tuple([float(self.tick), self.tick * DT_S] + [0.5] * (N_COLUMNS - 2))
            age = age_s + k * DT_S if not engaged else 0.0
            self.recorder.record(row, engaged=engaged, epoch=epoch, command_age_s=age)
            self.tick += 1


def test_episodes_follow_the_master_streams(tmp_path: Path) -> None:
    dataset = Dataset.create(tmp_path / "ds")
    recorder = SessionRecorder(dataset, SlaveConfig(), participant=3, idle_end_s=0.2)
    ticks = _Ticks(recorder)
    ticks.run(100, engaged=False, epoch=None, age_s=math.nan)  # no master yet: nothing
    assert not recorder.recording
    ticks.run(500, engaged=True, epoch=11)  # master A
    ticks.run(300, engaged=False, epoch=11, age_s=0.051)  # A died: held, then idle → ends
    assert not recorder.recording
    ticks.run(250, engaged=True, epoch=22)  # master B
    ticks.run(40, engaged=False, epoch=22, age_s=0.051)  # a short outage: same episode
    ticks.run(60, engaged=True, epoch=22)
    ticks.run(200, engaged=True, epoch=33)  # C takes over directly: a new episode
    infos = recorder.close()
    assert [i.status for i in infos] == ["complete"] * 3
    # A: 500 engaged rows and the held ones until the master was silent for 0.2 s.
    idle_rows = next(k for k in range(300) if 0.051 + k * DT_S >= 0.2) + 1
    assert [i.rows for i in infos] == [500 + idle_rows, 350, 200]
    assert [i.meta.trial for i in infos] == [0, 1, 2]
    assert {i.meta.participant for i in infos} == {3}
    assert [i.meta.link_profile["command_epoch"] for i in infos] == [11, 22, 33]
    episode = dataset.load(infos[1].episode_id)
    assert episode.info.columns == RECORD_COLUMNS
    np.testing.assert_array_equal(episode.column("tick"), np.arange(100 + 500 + 300, 1250))
    assert dataset.check() == []
    # A slave restarted on the same dataset numbers its trials on.
    again = SessionRecorder(Dataset.open(tmp_path / "ds"), SlaveConfig(), participant=3)
    ticks = _Ticks(again)
    ticks.run(20, engaged=True, epoch=44)
    (info,) = again.close()
    assert info.meta.trial == 3 and info.rows == 20


def test_an_idle_end_shorter_than_the_watchdog_is_refused(tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match="idle_end_s"):
        SessionRecorder(Dataset.create(tmp_path / "ds"), SlaveConfig(), idle_end_s=0.01)


def test_a_lockstep_session_is_recorded_as_the_slave_applied_it(tmp_path: Path) -> None:
    dataset = Dataset.create(tmp_path / "ds")
    scfg = SlaveConfig()
    recorder = SessionRecorder(dataset, scfg, participant=1)

    def on_tick(tick: int, master: MasterSide, slave: SlaveSide) -> None:
        recorder.record_side(slave)

    mcfg = MasterConfig()
    result = run_pair(mcfg, scfg, build_operator(mcfg), 1.5, "lockstep", on_tick=on_tick)
    (info,) = recorder.close()
    table = result.slave.table
    hold = table.column("hold")
    first = int(np.argmax(hold == 0.0))
    assert info.status == "complete"
    assert info.rows == table.rows - first
    episode = dataset.load(info.episode_id)
    for name in SLAVE_COLUMNS:
        np.testing.assert_array_equal(episode.column(name), table.column(name)[first:])
    patient = episode.column("patient_force_n")
    assert np.all(np.isfinite(patient)) and np.ptp(patient) > 0.0
