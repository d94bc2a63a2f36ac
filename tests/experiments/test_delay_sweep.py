"""Delay sweep, judged from the raw signals: the delayed direct reflection creates energy, with
the master-port damper too, TDPA does not; the verdict reads no controller's bookkeeping; the
guard's activity is counted against stability."""

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from telerehab.cli import main
from telerehab.data import Dataset
from telerehab.experiments.stability import ENERGY_GENERATED_J
from telerehab.experiments.sweep_metrics import point_verdict

pytestmark = pytest.mark.slow

MODES = ("off", "off_damped", "tdpa")


@pytest.fixture(scope="module")
def sweep(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    out = tmp_path_factory.mktemp("sweep") / "run"
    assert main(["experiment", "delay-sweep", "--delays-ms", "0,50", "--trials", "1",
                 "--passivity", ",".join(MODES), "--out", str(out), "--quiet",
                 "--rerun", "off"]) == 0
    result: dict[str, Any] = json.loads((out / "report.json").read_text())
    assert (out / "figures" / "metrics_vs_delay.png").stat().st_size > 10_000
    assert (out / "figures" / "contact_largest_delay.png").stat().st_size > 10_000
    return out, result


@pytest.fixture(scope="module")
def report(sweep: tuple[Path, dict[str, Any]]) -> dict[str, Any]:
    return sweep[1]


def _row(report: dict[str, Any], delay: float, mode: str) -> dict[str, Any]:
    (row,) = [r for r in report["rows"] if r["delay_ms"] == delay and r["passivity"] == mode]
    return row


def test_every_row_has_the_documented_keys(report: dict[str, Any]) -> None:
    assert len(report["rows"]) == 6
    for row in report["rows"]:
        for key in ("delay_ms", "passivity", "stable", "unstable_reasons",
                    "channel_energy_generated_j", "guard_active_ticks", "oscillation_n",
                    "rms_position_error_mm", "rms_force_error_n", "peak_force_n",
                    "drawer_opened", "gmr_var_mean", "imitation_reached",
                    "energy_dissipated_j", "demo_channel_energy_generated_j",
                    "contact_channel_energy_generated_j", "contact_observer_generated_j"):
            assert key in row, key
        assert row["stable"] == (not row["unstable_reasons"])
    assert set(report["smallest_unstable_delay_ms"]) == set(MODES)


def test_at_50_ms_the_raw_audit_finds_energy_created_without_tdpa_and_none_with_it(
    report: dict[str, Any],
) -> None:
    for mode in ("off", "off_damped"):  # the damper alone does not make the channel passive
        row = _row(report, 50.0, mode)
        assert not row["stable"] and "energy" in row["unstable_reasons"], mode
        assert row["channel_energy_generated_j"] > ENERGY_GENERATED_J, mode
    # Undamped, the channel creates far more (the 3 Hz command filter shrinks the damped case).
    assert _row(report, 50.0, "off")["channel_energy_generated_j"] > 10 * ENERGY_GENERATED_J
    tdpa = _row(report, 50.0, "tdpa")
    assert "energy" not in tdpa["unstable_reasons"]
    assert tdpa["channel_energy_generated_j"] < ENERGY_GENERATED_J
    assert report["smallest_physically_unstable_delay_ms"]["off"] == 0.0


def test_the_verdict_reads_no_observer_or_controller_column(
    sweep: tuple[Path, dict[str, Any]],
) -> None:
    out, report = sweep
    for mode in MODES:
        row = _row(report, 50.0, mode)
        name = f"d50ms_{mode}"
        dataset = Dataset.open(out / "datasets" / name)
        run = dict(np.load(out / "contact" / f"{name}.npz"))
        for key in list(run):
            if "energy" in key or "pc_" in key:
                run[key] = np.full_like(run[key], np.nan)  # the bookkeeping, wiped
        verdict = point_verdict(
            dataset, dataset.episodes(), run, 1e-3, 1.0, report["force_limit_n"]
        )
        for key in ("stable", "channel_energy_generated_j", "oscillation_n",
                    "guard_active_ticks"):
            assert verdict[key] == row[key], (mode, key)


def test_without_delay_the_damped_channel_is_stable_in_the_physics_but_the_guard_holds_it(
    report: dict[str, Any],
) -> None:
    for mode in ("off_damped", "tdpa"):
        row = _row(report, 0.0, mode)
        # No energy created, no oscillation, under the limit: only the guard says "not stable"
        # (the stiff contact saturates the master's motors and the force guard caps the push).
        assert row["unstable_reasons"] == ["guard"], (mode, row["unstable_reasons"])
        assert row["contact_force_limit_ticks"] > 0 and row["drawer_opened"]
    # Direct reflection without the damper already creates energy at 0 ms (the sampled loop).
    assert "energy" in _row(report, 0.0, "off")["unstable_reasons"]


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
                 "--passivity", "off,tdpa", "--clock", "realtime", "--out", str(out),
                 "--quiet", "--rerun", "off"]) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["clock"] == "realtime"
    off, tdpa = _row(report, 50.0, "off"), _row(report, 50.0, "tdpa")
    # Each trial ran as `telerehab slave` + `telerehab master` from the point's own TOMLs.
    for name in ("d50ms_off", "d50ms_tdpa"):
        for role in ("master", "slave"):
            assert (out / "configs" / name / f"{role}.toml").is_file()
            assert (out / "configs" / name / "contact" / f"{role}.toml").is_file()
    assert not off["stable"] and "energy" in off["unstable_reasons"]
    assert off["channel_energy_generated_j"] > tdpa["channel_energy_generated_j"]
    assert tdpa["drawer_opened"] and tdpa["imitation_reached"]
    assert tdpa["peak_force_n"] < report["force_limit_n"]
