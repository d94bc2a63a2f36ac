"""Seed 002 end to end: the robot-assisted patient opens the drawer, within the force limit."""

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from telerehab.cli import main
from telerehab.learning.stiffness import load_stiffness

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("assist") / "run"
    assert main(["experiment", "assist", "--seed", "3", "--out", str(out), "--quiet",
                 "--rerun", "off"]) == 0
    return out


@pytest.fixture(scope="module")
def report(run: Path) -> dict[str, Any]:
    result: dict[str, Any] = json.loads((run / "report.json").read_text())
    return result


def test_the_robot_assisted_patient_reaches_the_goal_within_the_force_limit(
    run: Path, report: dict[str, Any]
) -> None:
    improved = report["improved"]
    assert len(improved["runs"]) == 3
    for r in improved["runs"]:
        with np.load(run / "reproduction" / f"affine_run{r['run']}.npz") as sig:
            x, f_assist = sig["s_m"], sig["assist_force_n"]
        assert abs(x[-1] - report["goal_m"]) <= 0.005, r
        assert np.abs(f_assist).max() <= report["force_limit_n"]
        assert f_assist.min() >= 0.0  # assists, never resists
    assert improved["max_assist_force_n"] <= report["force_limit_n"]


def test_the_report_compares_both_methods_with_the_paper(run: Path,
                                                         report: dict[str, Any]) -> None:
    for name in ("plain", "improved"):
        for key in ("mae_n", "ae_max_n"):
            assert report[name][key] > 0.0
        assert -1.0 <= report[name]["rho"] <= 1.0
    # The improvement is measured against the plain method on the same data.
    assert report["improved"]["mae_n"] < report["plain"]["mae_n"]
    assert report["improved"]["ae_max_n"] < report["plain"]["ae_max_n"]
    md = (run / "report.md").read_text()
    assert "1.8763" in md and "8.012" in md and "0.4034" in md
    for name in ("fig6_components.png", "fig7_assist_force.png", "fig8_net_force.png"):
        assert (run / "figures" / name).stat().st_size > 10_000
    model = load_stiffness(run / "models" / "stiffness_plain.npz")
    assert model.gmm.n_components == 12


def test_the_same_seed_gives_the_same_report(tmp_path: Path) -> None:
    texts = []
    for name in ("a", "b"):
        assert main(["experiment", "assist", "--seed", "5", "--runs", "1", "--out",
                     str(tmp_path / name), "--quiet", "--rerun", "off"]) == 0
        texts.append((tmp_path / name / "report.json").read_text())
    assert texts[0] == texts[1]
