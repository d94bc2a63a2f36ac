"""Delay sweep: without passivity the delayed stiff contact breaks the force limit; with it, not."""

import json
from pathlib import Path
from typing import Any

import pytest

from telerehab.cli import main

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def report(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    out = tmp_path_factory.mktemp("sweep") / "run"
    assert main(["experiment", "delay-sweep", "--delays-ms", "0,50", "--trials", "1",
                 "--out", str(out), "--quiet", "--rerun", "off"]) == 0
    result: dict[str, Any] = json.loads((out / "report.json").read_text())
    assert (out / "figures" / "metrics_vs_delay.png").stat().st_size > 10_000
    assert (out / "figures" / "contact_largest_delay.png").stat().st_size > 10_000
    return result


def _row(report: dict[str, Any], delay: float, mode: str) -> dict[str, Any]:
    (row,) = [r for r in report["rows"] if r["delay_ms"] == delay and r["passivity"] == mode]
    return row


def test_every_row_has_the_documented_keys(report: dict[str, Any]) -> None:
    assert len(report["rows"]) == 4
    for row in report["rows"]:
        for key in ("delay_ms", "passivity", "stable", "rms_position_error_mm",
                    "rms_force_error_n", "peak_force_n", "drawer_opened", "gmr_var_mean",
                    "imitation_reached", "energy_dissipated_j"):
            assert key in row, key


def test_without_passivity_the_50_ms_link_generates_energy_and_with_it_not(
    report: dict[str, Any],
) -> None:
    limit = report["force_limit_n"]
    off, tdpa = _row(report, 50.0, "off"), _row(report, 50.0, "tdpa")
    assert off["contact_network_generated_j"] > 0.5 and not off["stable"]
    # TDPA keeps each port's observed energy >= -E_tol (1 mJ): the link creates at most that.
    assert tdpa["contact_network_generated_j"] <= 2e-3
    assert tdpa["peak_force_n"] < limit and tdpa["stable"]
    assert tdpa["energy_dissipated_j"] > 0.0 and off["energy_dissipated_j"] == 0.0
    assert tdpa["drawer_opened"] and tdpa["imitation_reached"]
    assert report["smallest_unstable_delay_ms"]["off"] == 50.0
    assert report["smallest_unstable_delay_ms"]["tdpa"] is None


def test_without_delay_both_settings_are_stable(report: dict[str, Any]) -> None:
    for mode in ("off", "tdpa"):
        row = _row(report, 0.0, mode)
        assert row["stable"] and row["drawer_opened"], row


def test_the_same_seed_gives_the_same_report_in_turn_and_in_worker_processes(
    tmp_path: Path,
) -> None:
    texts = []
    for name, jobs in (("a", "1"), ("b", "2")):
        assert main(["experiment", "delay-sweep", "--delays-ms", "0,20", "--passivity", "tdpa",
                     "--trials", "1", "--out", str(tmp_path / name), "--quiet",
                     "--rerun", "off", "--jobs", jobs]) == 0
        texts.append((tmp_path / name / "report.json").read_text())
    assert texts[0] == texts[1]
    assert len(json.loads(texts[0])["rows"]) == 2


def test_the_realtime_sweep_refuses_parallel_points(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["experiment", "delay-sweep", "--delays-ms", "50", "--clock", "realtime",
                 "--jobs", "2", "--out", str(tmp_path / "rt"), "--quiet", "--rerun", "off"]) == 2
    err = capsys.readouterr().err
    assert "jobs = 2" in err and "one point at a time" in err
    assert not (tmp_path / "rt" / "datasets").exists()


@pytest.mark.integration
def test_the_realtime_sweep_runs_every_trial_as_two_processes(tmp_path: Path) -> None:
    out = tmp_path / "rt"
    assert main(["experiment", "delay-sweep", "--delays-ms", "50", "--trials", "1",
                 "--clock", "realtime", "--out", str(out), "--quiet", "--rerun", "off"]) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["clock"] == "realtime"
    off, tdpa = _row(report, 50.0, "off"), _row(report, 50.0, "tdpa")
    # Each trial ran as `telerehab slave` + `telerehab master` from the point's own TOMLs.
    for name in ("d50ms_off", "d50ms_tdpa"):
        for role in ("master", "slave"):
            assert (out / "configs" / name / f"{role}.toml").is_file()
            assert (out / "configs" / name / "contact" / f"{role}.toml").is_file()
    assert off["contact_network_generated_j"] > 0.5 and not off["stable"]
    # Master columns are resampled onto the slave's wall clock: allow a few mJ beyond E_tol.
    assert tdpa["contact_network_generated_j"] < 0.01
    assert tdpa["stable"] and tdpa["drawer_opened"] and tdpa["imitation_reached"]
    assert tdpa["peak_force_n"] < report["force_limit_n"]
