"""``telerehab data ls|show|check|export``."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from telerehab.cli import main
from telerehab.data import Dataset
from telerehab.robot.columns import SLAVE_COLUMNS

from .conftest import make_meta

Filled = tuple[Dataset, list[np.ndarray]]


def test_ls_prints_one_line_per_episode(filled: Filled, capsys: pytest.CaptureFixture[str]) -> None:
    dataset, _ = filled
    dataset.begin_episode(make_meta(participant=7), ("time_s",)).abort("therapist stopped")
    assert main(["data", "ls", str(dataset.root)]) == 0
    header, *lines = capsys.readouterr().out.splitlines()
    assert header.split() == ["id", "participant", "modality", "trial", "status", "rows",
                              "duration_s"]
    assert [line.split() for line in lines] == [
        ["000001", "0", "tmkt", "2", "complete", "1234", "1.233"],
        ["000002", "1", "rmkt", "2", "complete", "300", "0.299"],
        ["000003", "2", "tmkt", "2", "complete", "2", "0.001"],
        ["000004", "7", "tmkt", "2", "incomplete", "0", "0.000"],
    ]


def test_show_prints_meta_and_column_statistics(
    filled: Filled, capsys: pytest.CaptureFixture[str]
) -> None:
    dataset, tables = filled
    assert main(["data", "show", str(dataset.root), "2"]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"episode 000002 (complete) in {dataset.root}\n")
    assert '"participant": 1' in out and '"sha256": "' in out and '"delay_s": 0.05' in out
    rows = {line.split()[0]: line.split() for line in out.splitlines()[1:]}
    assert rows["column"] == ["column", "unit", "min", "mean", "max", "non-finite"]
    force = tables[1][:, SLAVE_COLUMNS.index("force_n")]
    name, unit, lo, mean, hi, nonfinite = rows["force_n"]
    assert unit == "N" and nonfinite == "0"
    np.testing.assert_allclose([float(lo), float(mean), float(hi)],
                               [force.min(), force.mean(), force.max()], rtol=1e-5)
    assert rows["cmd_age_s"][-1] == str(int(np.isnan(tables[1][:, 13]).sum()))


def test_check_exits_0_when_consistent_and_2_naming_each_bad_file(
    filled: Filled, capsys: pytest.CaptureFixture[str]
) -> None:
    dataset, _ = filled
    assert main(["data", "check", str(dataset.root)]) == 0
    assert capsys.readouterr().out.strip() == f"{dataset.root}: ok (3 episodes: 3 complete)"
    npz = dataset.episode_dir("000001") / "signals.npz"
    npz.write_bytes(npz.read_bytes()[:1000])
    meta = dataset.episode_dir("000003") / "meta.json"
    meta.write_text("{")
    assert main(["data", "check", str(dataset.root)]) == 2
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 3, lines  # the npz, the meta, and the index entry it no longer backs
    assert lines[0].startswith(f"{npz}: truncated or extended: 1000 bytes, meta.json says ")
    assert lines[1].startswith(f"{meta}: not valid JSON")
    assert lines[2] == (f"{dataset.root / 'index.json'}: lists episode 000003, which has no "
                        "valid episodes/000003/meta.json")


def test_check_repair_recovers_before_checking(
    filled: Filled, capsys: pytest.CaptureFixture[str]
) -> None:
    dataset, _ = filled
    (dataset.root / "index.json").unlink()
    assert main(["data", "check", str(dataset.root)]) == 2
    assert capsys.readouterr().out.strip() == f"{dataset.root / 'index.json'}: missing"
    assert main(["data", "check", "--repair", str(dataset.root)]) == 0
    captured = capsys.readouterr()
    assert "rewrote index.json" in captured.err and "ok (3 episodes" in captured.out


def test_export_one_episode_to_csv_reads_back_exactly(
    filled: Filled, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    dataset, tables = filled
    out = tmp_path / "one.csv"
    assert main(["data", "export", str(dataset.root), "000001", "--csv", str(out)]) == 0
    assert capsys.readouterr().out.strip() == f"{out}: 1234 rows × {len(SLAVE_COLUMNS)} columns"
    with out.open(newline="") as fh:
        assert next(csv.reader(fh)) == list(SLAVE_COLUMNS)
    back = np.loadtxt(out, delimiter=",", skiprows=1)
    np.testing.assert_array_equal(back, tables[0])  # NaN == NaN here; %.17g is bit-exact


def test_export_all_writes_every_loadable_episode(
    filled: Filled, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    dataset, tables = filled
    dataset.begin_episode(make_meta(), ("time_s",)).abort("stopped")
    out = tmp_path / "csv"
    assert main(["data", "export", str(dataset.root), "--csv", str(out)]) == 0
    assert "skipped episode 000004 (incomplete)" in capsys.readouterr().out
    assert sorted(p.name for p in out.iterdir()) == [
        f"00000{k}.{ext}" for k in (1, 2, 3) for ext in ("csv", "meta.json")
    ]
    np.testing.assert_array_equal(np.loadtxt(out / "000003.csv", delimiter=",", skiprows=1),
                                  tables[2])
    assert json.loads((out / "000002.meta.json").read_text())["rows"] == 300


def test_errors_are_one_line_and_exit_2(
    filled: Filled, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    dataset, _ = filled
    assert main(["data", "show", str(dataset.root), "42"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == (f"telerehab: error: {dataset.root}: no episode '000042'; "
                   "available: 000001, 000002, 000003")
    assert main(["data", "ls", str(tmp_path / "nothing")]) == 2
    assert capsys.readouterr().err.count("\n") == 1


def test_bench_prints_its_figures_and_a_json_line(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["data", "bench", "--rows", "600"]) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert result["rows"] == 600 and result["chunk_rows"] == 250
    for key in ("append_us_median", "handoff_us_median", "flush_us_median",
                "baseline_row_write_us_median", "finish_ms"):
        assert result[key] > 0.0, key
