import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from telerehab.cli import main

ROOT = Path(__file__).resolve().parents[1]


def test_bench_slave_json_last_line_has_the_keys() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "telerehab.cli", "bench", "slave", "--json", "--duration-s", "0.5"],
        capture_output=True, text=True, check=True, cwd=ROOT, timeout=300,
    )
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    for key in ("tick_us_median", "tick_us_p99", "realtime_factor", "tde_rms_error_m",
                "no_tde_rms_error_m", "baseline_mj_step_us_median"):
        assert isinstance(result[key], float) and result[key] > 0.0


@pytest.mark.slow
def test_demo_gives_the_same_numbers_in_one_process_and_in_worker_processes(
    tmp_path: Path,
) -> None:
    texts = []
    for run, jobs in (("a", "1"), ("b", "2")):
        assert main(["demo", "--out", str(tmp_path / run), "--quiet", "--rerun", "off",
                     "--jobs", jobs]) == 0
        texts.append((tmp_path / run / "report.json").read_text())
    assert texts[0] == texts[1]
    report = json.loads(texts[0])
    assert report["participants"] == 2 and report["trials"] == 3 and report["all_reached"]
    assert (tmp_path / "a" / "report.md").read_text().startswith("# RMKT vs TMKT")
    # The episodes carry the same ids and, but for the wall clock, the same signals.
    for name in ("dataset/episodes/000001/signals.npz", "dataset/episodes/000012/signals.npz",
                 "imitation/p2_tmkt.npz"):
        a, b = np.load(tmp_path / "a" / name), np.load(tmp_path / "b" / name)
        assert a.files == b.files
        for key in a.files:
            if not key.endswith("wall_time_s") and a[key].dtype.kind == "f":
                np.testing.assert_array_equal(a[key], b[key], err_msg=f"{name}: {key}")


def test_bad_config_exits_non_zero_with_one_line(tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[safety]\nmax_force_n = -1\n")
    assert main(["config", "check", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "safety.max_force_n = -1" in err


def test_config_check_accepts_both_shipped_configs(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["config", "check", "configs/slave.toml"]) == 0
    assert main(["config", "check", "configs/master.toml"]) == 0
    out = capsys.readouterr().out
    assert "ok (slave" in out and "ok (master" in out


def test_a_bad_override_on_the_command_line_is_one_line(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["teleop", "--duration-s", "0.01", "--loss", "1.5"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "loss_prob" in err[0] and "command line" in err[0]
