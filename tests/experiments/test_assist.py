"""Seed 002 end to end: both therapist populations, the ablation, the two comparisons."""

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from telerehab.cli import main
from telerehab.experiments.assist import ABLATION, POPULATIONS, summarise, winners
from telerehab.learning.stiffness import load_stiffness

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("assist") / "run"
    assert main(["experiment", "assist", "--seed", "3", "--runs", "2", "--out", str(out),
                 "--quiet", "--rerun", "off"]) == 0
    return out


@pytest.fixture(scope="module")
def report(run: Path) -> dict[str, Any]:
    result: dict[str, Any] = json.loads((run / "report.json").read_text())
    return result


def test_every_population_has_every_ablation_row_with_both_comparisons(
    report: dict[str, Any],
) -> None:
    assert set(report["ablation"]) == set(POPULATIONS)
    for rows in report["ablation"].values():
        assert [r["method"] for r in rows] == list(ABLATION)
        for r in rows:
            for key in ("mae_n", "ae_max_n", "rho", "goal_shortfall_mm"):
                assert r[key] is not None, (r["method"], key)
            assert {"mae_n", "ae_max_n", "rho"} <= set(r["vs_therapist"])
            assert r["vs_therapist"]["mae_n"] is not None
            assert len(r["runs"]) == 2


def test_the_robot_applies_the_saved_model_and_the_figures_are_what_the_runs_say(
    run: Path, report: dict[str, Any]
) -> None:
    """The recorded f_T is the saved model at the recorded position; shortfall from the file."""
    for pop in POPULATIONS:
        goal = report["populations"][pop]["goal_m"]
        for method in ("plain", "affine"):
            model = load_stiffness(run / pop / "models" / f"stiffness_{method}.npz")
            row = next(r for r in report["ablation"][pop] if r["method"] == method)
            for r in row["runs"]:
                with np.load(run / pop / "reproduction" / f"{method}_run{r['run']}.npz") as sig:
                    x, f = sig["s_m"], sig["assist_force_n"]
                # f_T at tick k is computed from the position before the tick's step.
                np.testing.assert_allclose(f[1::97], model.force_n(x[:-1:97, None])[:, 0],
                                           atol=1e-9)
                assert r["goal_shortfall_mm"] == pytest.approx(1e3 * (goal - x[-1]))
                assert r["reached"] == (abs(goal - x[-1]) <= 0.005)


def test_assistance_helps_the_patient_further_than_alone(report: dict[str, Any]) -> None:
    """Every method's reproductions end further open than where the patient alone stops."""
    for pop in POPULATIONS:
        alone_m = max(report["populations"][pop]["patient_alone_stops_m"])
        for row in report["ablation"][pop]:
            for r in row["runs"]:
                assert r["final_position_m"] > alone_m + 0.02, (pop, row["method"])


def test_the_report_says_who_wins_and_puts_the_paper_beside(run: Path,
                                                            report: dict[str, Any]) -> None:
    md = (run / "report.md").read_text()
    assert "1.8763" in md and "8.012" in md and "0.4034" in md
    for pop in POPULATIONS:
        wins = report["populations"][pop]["winners"]
        assert wins == json.loads(json.dumps(winners(report["ablation"][pop])))
        best = min(report["ablation"][pop], key=lambda r: r["vs_therapist"]["mae_n"])
        assert wins["vs_therapist.mae_n"]["method"] == best["method"]
        assert f"f_T vs therapist MAE: **`{best['method']}`**" in md
        for name in ("fig6_components.png", "fig7_assist_force.png", "fig8_net_force.png",
                     "fig9_assistance.png"):
            assert (run / pop / "figures" / name).stat().st_size > 10_000
    summary = summarise([report, report])
    row = summary["velocity_reaction"]["affine"]
    affine = next(r for r in report["ablation"]["velocity_reaction"] if r["method"] == "affine")
    assert row["mae_n"]["min"] == row["mae_n"]["max"] == pytest.approx(affine["mae_n"])


def test_one_population_alone_repeats_itself_and_its_figures_in_both(
    tmp_path: Path, report: dict[str, Any]
) -> None:
    """Same seed → same bytes; each population has its own random stream."""
    texts = []
    for name in ("a", "b"):
        assert main(["experiment", "assist", "--seed", "3", "--runs", "2", "--therapist",
                     "velocity_reaction", "--out", str(tmp_path / name), "--quiet",
                     "--rerun", "off"]) == 0
        texts.append((tmp_path / name / "report.json").read_text())
    assert texts[0] == texts[1]
    alone = json.loads(texts[0])
    assert list(alone["ablation"]) == ["velocity_reaction"]
    assert alone["ablation"]["velocity_reaction"] == report["ablation"]["velocity_reaction"]
