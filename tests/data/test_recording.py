from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from telerehab import __version__
from telerehab.data import Dataset, EpisodeMeta, unit_of
from telerehab.errors import DatasetError
from telerehab.robot.columns import SLAVE_COLUMNS
from telerehab.teleoperator.side import MASTER_COLUMNS

from .conftest import PERIOD_S, make_meta, record, slave_table
from .recorder_proc import COLUMNS as PROC_COLUMNS
from .recorder_proc import expected_table

ROOT = Path(__file__).resolve().parents[2]
PROC = Path(__file__).with_name("recorder_proc.py")


def test_round_trip_is_exact(dataset: Dataset, rng: np.random.Generator) -> None:
    table = slave_table(rng, 1234)
    info = record(dataset, table)
    assert info.status == "complete" and info.rows == 1234 and info.episode_id == "000001"
    episode = dataset.load(info.episode_id)
    np.testing.assert_array_equal(episode.table(), table)
    assert episode.info == info == dataset.info("1")
    assert episode.info.meta == make_meta()
    assert episode.info.meta.software_version == __version__
    assert episode.info.units[SLAVE_COLUMNS.index("sd_m_s")] == "m/s"
    np.testing.assert_allclose(info.duration_s, 1.233, rtol=0, atol=1e-12)
    assert not episode.time_s.flags.writeable
    assert dataset.check() == []
    assert not (dataset.episode_dir("000001") / "signals.f64").exists()


def test_plain_numpy_and_json_read_it_without_the_package(
    dataset: Dataset, rng: np.random.Generator
) -> None:
    table = slave_table(rng, 300)
    record(dataset, table)
    index = json.loads((dataset.root / "index.json").read_text())
    (entry,) = index["episodes"]
    folder = dataset.root / "episodes" / entry["episode_id"]
    meta = json.loads((folder / "meta.json").read_text())
    data = (folder / "signals.npz").read_bytes()
    assert hashlib.sha256(data).hexdigest() == meta["sha256"] == entry["sha256"]
    assert len(data) == meta["data_bytes"]
    names = [c["name"] for c in meta["columns"]]
    assert names == list(SLAVE_COLUMNS)
    with np.load(folder / "signals.npz") as signals:
        assert sorted(signals.files) == sorted(names)
        np.testing.assert_array_equal(np.stack([signals[n] for n in names], axis=1), table)
    assert meta["participant"] == 3 and meta["modality"] == "tmkt" and meta["trial"] == 2
    assert meta["link_profile"]["delay_s"] == 0.05 and meta["config"]["seed"] == 42
    assert meta["control_period_s"] == PERIOD_S and meta["status"] == "complete"


def test_ids_increase_and_recorders_can_interleave(dataset: Dataset) -> None:
    a = dataset.begin_episode(make_meta(trial=0), ("time_s", "x_m"))
    b = dataset.begin_episode(make_meta(trial=1), ("time_s", "x_m"))
    for i in range(600):
        a.append_row((i * PERIOD_S, 1.0))
        b.append_row((i * PERIOD_S, 2.0))
    a.finish()
    b.finish()
    assert [(i.episode_id, i.status, i.meta.trial) for i in dataset.episodes()] == [
        ("000001", "complete", 0),
        ("000002", "complete", 1),
    ]
    assert dataset.load("000002").column("x_m").tolist() == [2.0] * 600
    assert dataset.check() == []


def test_an_episode_can_be_begun_under_a_planned_id(dataset: Dataset) -> None:
    assert dataset.next_episode_id() == "000001"
    later = dataset.begin_episode(make_meta(trial=1), ("time_s", "x_m"), episode_id="000002")
    first = dataset.begin_episode(make_meta(trial=0), ("time_s", "x_m"), episode_id="000001")
    for recorder in (later, first):
        recorder.append_row((0.0, 1.0))
        recorder.finish()
    assert [(i.episode_id, i.meta.trial) for i in dataset.episodes()] == [
        ("000001", 0), ("000002", 1)
    ]
    assert dataset.next_episode_id() == "000003"
    assert dataset.check() == []


@pytest.mark.parametrize(
    ("episode_id", "match"),
    [("000001", "exists already"), ("12", "six or more decimal digits"),
     ("../000009", "six or more decimal digits")],
)
def test_a_planned_id_that_is_taken_or_malformed_is_refused(
    dataset: Dataset, episode_id: str, match: str
) -> None:
    with dataset.begin_episode(make_meta(), ("time_s", "x_m")) as recorder:
        recorder.append_row((0.0, 1.0))
    with pytest.raises(DatasetError, match=match):
        dataset.begin_episode(make_meta(), ("time_s", "x_m"), episode_id=episode_id)
    assert [i.episode_id for i in dataset.episodes()] == ["000001"]
    assert dataset.check() == []


def test_exception_in_the_block_marks_incomplete_and_keeps_the_raw_rows(
    dataset: Dataset,
) -> None:
    with pytest.raises(RuntimeError, match="safety stop"):
        with dataset.begin_episode(make_meta(), ("time_s", "x_m")) as recorder:
            for i in range(700):
                recorder.append_row((i * PERIOD_S, float(i)))
            raise RuntimeError("safety stop")
    info = dataset.info(recorder.episode_id)
    assert info.status == "incomplete" and "safety stop" in info.reason and info.rows == 700
    raw = np.fromfile(dataset.episode_dir(info.episode_id) / "signals.f64", dtype="<f8")
    np.testing.assert_array_equal(raw.reshape(-1, 2)[:, 1], np.arange(700.0))
    with pytest.raises(DatasetError, match=r"meta\.json: episode 000001 is incomplete"):
        dataset.load(info.episode_id)
    assert dataset.check() == []


def test_finish_refuses_timestamps_that_do_not_increase(dataset: Dataset) -> None:
    recorder = dataset.begin_episode(make_meta(), ("time_s", "x_m"))
    for t in (0.0, 0.001, 0.001, 0.003):
        recorder.append_row((t, 0.0))
    with pytest.raises(DatasetError, match="does not increase strictly at row 2"):
        recorder.finish()
    assert dataset.info(recorder.episode_id).status == "incomplete"


def test_an_episode_without_rows_is_incomplete(dataset: Dataset) -> None:
    with dataset.begin_episode(make_meta(), ("time_s",)) as recorder:
        pass
    assert recorder.info.status == "incomplete" and recorder.info.reason == "finished without rows"


def test_append_row_refuses_wrong_lengths_and_closed_recorders(dataset: Dataset) -> None:
    recorder = dataset.begin_episode(make_meta(), ("time_s", "x_m"))
    with pytest.raises(DatasetError, match=r"got 1 values, expected 2 \(time_s, x_m\)"):
        recorder.append_row((0.0,))
    recorder.append_row((0.0, 1.0))
    recorder.finish()
    with pytest.raises(DatasetError, match="append_row after finished"):
        recorder.append_row((0.001, 1.0))
    with pytest.raises(DatasetError, match="finish after finished"):
        recorder.finish()


@pytest.mark.parametrize(
    ("columns", "message"),
    [
        ((), "at least one column"),
        (("time_s", "time_s"), "duplicate column names: time_s"),
        (("time_s", "bad name"), "not an identifier"),
        (("t",), "time column 'time_s' is not among the columns: t"),
    ],
)
def test_begin_episode_validates_columns(
    dataset: Dataset, columns: tuple[str, ...], message: str
) -> None:
    with pytest.raises(DatasetError, match=message):
        dataset.begin_episode(make_meta(), columns)
    assert dataset.episodes() == []


def test_meta_validation_names_the_field_and_the_choices() -> None:
    with pytest.raises(DatasetError, match="modality = 'both'; available: rmkt, tmkt"):
        make_meta(modality="both")
    with pytest.raises(DatasetError, match="participant = -1"):
        make_meta(participant=-1)
    with pytest.raises(DatasetError, match="config is not strict-JSON-serialisable"):
        EpisodeMeta(participant=0, modality="rmkt", trial=0, control_period_s=1e-3, seed=0,
                    link_profile={}, config={"limit": float("inf")})


def test_units_come_from_the_name_suffixes() -> None:
    units = {c: unit_of(c) for c in (*SLAVE_COLUMNS, *MASTER_COLUMNS)}
    assert units["time_s"] == units["cmd_age_s"] == "s"
    assert units["sd_ref_m_s"] == units["handle_m_s"] == "m/s"
    assert units["force_n"] == units["hand_force_n"] == "N"
    assert units["off_axis_m"] == units["s_m"] == "m"
    assert units["tick"] == units["hold"] == units["link_up"] == "1"


def test_open_leaves_a_live_recording_alone(dataset: Dataset) -> None:
    recorder = dataset.begin_episode(make_meta(), ("time_s", "x_m"))
    for i in range(600):
        recorder.append_row((i * PERIOD_S, 0.0))
    reopened = Dataset.open(dataset.root)
    assert reopened.repairs == ()
    assert reopened.info(recorder.episode_id).status == "recording"
    assert reopened.check() == []
    with pytest.raises(DatasetError, match="is recording"):
        reopened.load(recorder.episode_id)
    recorder.finish()
    assert reopened.load(recorder.episode_id).rows == 600


def test_a_live_raw_file_reads_with_plain_numpy_after_flush(dataset: Dataset) -> None:
    columns = ("tick", "time_s", "x_m")
    recorder = dataset.begin_episode(make_meta(), columns)
    for i in range(1100):
        recorder.append_row((float(i), i * PERIOD_S, -float(i)))
    recorder.flush()
    meta = json.loads((recorder.folder / "meta.json").read_text())
    names = [c["name"] for c in meta["columns"]]
    flat = np.fromfile(recorder.folder / "signals.f64", dtype="<f8")
    rows = flat[: flat.size // len(names) * len(names)].reshape(-1, len(names))
    np.testing.assert_array_equal(rows[:, 0], np.arange(1100.0))
    stats = recorder.stats()
    assert stats.rows == 1100 and stats.chunk_rows == 250 and stats.chunks_written == 5
    recorder.finish()


def _crash_after(dataset_path: Path, rows: int, tmp_path: Path) -> None:
    """Record ``rows`` rows in a subprocess that exits without finishing."""
    progress = tmp_path / "progress.i64"
    progress.write_bytes(bytes(24))
    subprocess.run([sys.executable, str(PROC), str(dataset_path), str(progress), "--rows",
                    str(rows)], check=True, cwd=ROOT, timeout=60, capture_output=True)


def test_recovery_keeps_whole_rows_with_valid_timestamps(tmp_path: Path) -> None:
    path = tmp_path / "ds"
    _crash_after(path, 1100, tmp_path)
    raw = path / "episodes" / "000001" / "signals.f64"
    row_bytes = 8 * len(PROC_COLUMNS)
    assert raw.stat().st_size == 1100 * row_bytes
    with raw.open("r+b") as fh:  # what a power cut may leave: zero rows, then a torn row
        fh.truncate(998 * row_bytes)
        fh.seek(0, 2)
        fh.write(bytes(3 * row_bytes + 13))
    before = json.loads((path / "index.json").read_text())
    assert [e["status"] for e in before["episodes"]] == ["recording"]
    dataset = Dataset.open(path)
    assert any("recovered 998 rows" in r for r in dataset.repairs)
    info = dataset.info("000001")
    assert info.status == "recovered" and info.rows == 998 and "killed" in info.reason
    np.testing.assert_array_equal(dataset.load("000001").table(), expected_table(1, 998))
    assert not raw.exists()
    assert dataset.check() == []
    assert Dataset.open(path).repairs == ()  # idempotent


def test_recovery_marks_incomplete_when_no_row_survived(tmp_path: Path) -> None:
    path = tmp_path / "ds"
    _crash_after(path, 0, tmp_path)
    dataset = Dataset.open(path)
    info = dataset.info("000001")
    assert info.status == "incomplete" and info.rows == 0 and "no usable row" in info.reason
    assert dataset.check() == []
