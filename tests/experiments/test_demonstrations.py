"""Demonstration trials of both modalities are recorded as complete, seeded episodes."""

from pathlib import Path

import numpy as np
import pytest

from telerehab.config.master import MasterConfig
from telerehab.config.slave import SlaveConfig
from telerehab.data import Dataset
from telerehab.errors import ConfigError
from telerehab.experiments.demonstrations import (
    RMKT_COLUMNS,
    TMKT_COLUMNS,
    SessionPlan,
    record_session,
    record_trial,
)

DURATION_S = 9.0


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> Dataset:
    dataset = Dataset.create(tmp_path_factory.mktemp("demos") / "ds")
    plan = SessionPlan(participants=(1,), trials=1, trial_duration_s=DURATION_S)
    record_session(dataset, MasterConfig(seed=5), SlaveConfig(seed=5), plan)
    return dataset


@pytest.mark.parametrize(("modality", "columns"), [("rmkt", RMKT_COLUMNS), ("tmkt", TMKT_COLUMNS)])
def test_each_modality_records_an_episode_that_opens_the_drawer(
    recorded: Dataset, modality: str, columns: tuple[str, ...]
) -> None:
    (info,) = [i for i in recorded.episodes() if i.meta.modality == modality]
    assert info.status == "complete" and info.rows == round(DURATION_S / 1e-3)
    assert info.columns == columns
    assert (info.meta.participant, info.meta.trial, info.meta.seed) == (1, 0, 5)
    ep = recorded.load(info.episode_id)
    assert np.all(np.diff(ep.column("time_s")) > 0)
    assert ep.column("drawer_m")[-1] >= 0.24
    # The reference the therapist followed ends at the full opening, and the patient's spring
    # pulls towards its rest position.
    assert ep.column("reference_m")[-1] == pytest.approx(0.25)
    expected_n = 40.0 * (0.15 - ep.column("drawer_m")[-1])  # drawer at the step's end, force
    assert ep.column("patient_force_n")[-1] == pytest.approx(expected_n, abs=1e-3)  # at its start
    assert np.abs(ep.column("hand_force_n")).max() > 5.0
    assert recorded.check() == []


def test_tmkt_episode_holds_the_link_profile_and_both_sides(recorded: Dataset) -> None:
    (info,) = [i for i in recorded.episodes() if i.meta.modality == "tmkt"]
    assert set(info.meta.link_profile) == {"command", "feedback"}
    ep = recorded.load(info.episode_id)
    # The slave applied the command after its limits; the master's rendered force is recorded.
    assert np.nanmax(np.abs(ep.column("cmd_velocity_m_s"))) <= 0.3 + 1e-9
    assert np.abs(ep.column("master_rendered_force_n")).max() > 1.0
    assert ep.column("hold")[-1] == 0.0


def test_the_same_seed_records_the_same_trial(tmp_path: Path) -> None:
    tables = []
    for run in range(2):
        dataset = Dataset.create(tmp_path / f"ds{run}")
        info = record_trial(dataset, MasterConfig(seed=9), SlaveConfig(seed=9), 2, "tmkt", 1, 3.0)
        ep = dataset.load(info.episode_id)
        tables.append({c: ep.column(c) for c in TMKT_COLUMNS if "wall_time" not in c})
    for column, values in tables[0].items():
        np.testing.assert_array_equal(values, tables[1][column], err_msg=column)


def test_a_bad_plan_is_refused_with_the_field() -> None:
    with pytest.raises(ConfigError, match="modalities"):
        SessionPlan(participants=(1,), trials=1, modalities=("rmkt", "vr"))  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="trials"):
        SessionPlan(participants=(1,), trials=0)


@pytest.mark.parametrize("options", [{"realtime": True}, {"processes": True}])
def test_real_time_trials_are_not_recorded_in_parallel(
    tmp_path: Path, options: dict[str, bool]
) -> None:
    dataset = Dataset.create(tmp_path / "ds")
    plan = SessionPlan(participants=(1,), trials=1, trial_duration_s=1.0)
    with pytest.raises(ConfigError, match="one at a time"):
        record_session(dataset, MasterConfig(), SlaveConfig(), plan, jobs=2, **options)
    assert dataset.episodes() == []


@pytest.mark.slow
def test_realtime_tmkt_trial_over_two_processes_is_recorded(tmp_path: Path) -> None:
    from telerehab.cli import main
    from tests.teleop.procs import free_port, session_name, write_configs

    port = free_port()
    slave_toml, master_toml = write_configs(
        tmp_path / "cfg", session_name("rec"), listen=f"tcp/127.0.0.1:{port}",
        connect=f"tcp/127.0.0.1:{port}",
    )
    out = tmp_path / "ds"
    assert main(["record", "--out", str(out), "--participants", "1", "--trials", "1",
                 "--modality", "tmkt", "--clock", "realtime", "--duration-s", "9", "--quiet",
                 "--master-config", str(master_toml), "--slave-config", str(slave_toml)]) == 0
    dataset = Dataset.open(out)
    (info,) = dataset.episodes()
    assert info.status == "complete" and info.columns == TMKT_COLUMNS
    assert 8.5 <= info.duration_s <= 9.1
    ep = dataset.load(info.episode_id)
    assert ep.column("drawer_m")[-1] >= 0.2
    assert np.all(ep.column("hold") == 0.0)  # the slave followed the master throughout
    # The master's columns are resampled onto the slave's wall clock: within one tick of it.
    lag_s = ep.column("wall_time_s") - ep.column("master_wall_time_s")
    assert np.abs(lag_s).max() <= 2e-3
    # Resuming the same plan records nothing twice.
    assert main(["record", "--out", str(out), "--participants", "1", "--trials", "1",
                 "--modality", "tmkt", "--quiet"]) == 0
    assert len(Dataset.open(out).episodes()) == 1
