"""The modality experiment: every skill drives the slave alone to the goal; the report is whole."""

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from telerehab.cli import main
from telerehab.data import Dataset
from telerehab.learning.skill import load_skill

PARTICIPANTS, TRIALS = 4, 5
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("modality") / "run"
    code = main(["experiment", "modality", "--participants", str(PARTICIPANTS), "--trials",
                 str(TRIALS), "--seed", "11", "--out", str(out), "--quiet"])  # saves a recording
    assert code == 0
    return out


@pytest.fixture(scope="module")
def report(run: Path) -> dict[str, Any]:
    result: dict[str, Any] = json.loads((run / "report.json").read_text())
    return result


def test_every_skill_stops_at_the_demonstrated_goal(run: Path, report: dict[str, Any]) -> None:
    rows = report["imitation"]
    assert {(r["participant"], r["modality"]) for r in rows} == {
        (p, m) for p in range(1, PARTICIPANTS + 1) for m in ("rmkt", "tmkt")
    }
    for r in rows:
        # Checked again from the recorded signals, not only from the report's own verdict.
        with np.load(run / "imitation" / f"p{r['participant']}_{r['modality']}.npz") as sig:
            x, v, stop_n = sig["s_m"], sig["sd_m_s"], sig["end_stop_force_n"]
        ds = Dataset.open(run / "dataset")
        finals = [ds.load(i.episode_id).column("s_m")[-1] for i in ds.episodes()
                  if (i.meta.participant, i.meta.modality) == (r["participant"], r["modality"])]
        goal = float(np.mean(finals))
        assert len(finals) == TRIALS and r["goal_m"] == pytest.approx(goal, abs=1e-12)
        label = f"P{r['participant']} {r['modality']}: final {x[-1]:.4f}, goal {goal:.4f}"
        assert abs(x[-1] - goal) <= 0.005, label
        assert np.max(x - goal) <= 0.005, label
        assert np.abs(v[-1000:]).max() < 0.001, label
        assert stop_n[-1000:].max() <= 5.0, label
        assert r["reached"], label


def test_the_report_has_the_table_the_t_test_and_the_figures(
    run: Path, report: dict[str, Any]
) -> None:
    assert len(report["table"]) == 2 * PARTICIPANTS
    for row in report["table"]:
        assert set(row) == {"participant", "modality", "var_mean", "var_max", "var_min"}
        assert 0.0 < row["var_min"] <= row["var_mean"] <= row["var_max"]
    tt = report["t_test"]
    assert np.isfinite(tt["statistic"]) and 0.0 < tt["p_value"] <= 1.0
    for name in ("fig7_rmkt.png", "fig7_tmkt.png", "fig8_boxplot.png", "time_gmr_rmkt.png"):
        assert (run / "figures" / name).stat().st_size > 10_000, name
    md = (run / "report.md").read_text()
    assert "273.4" in md and "0.0348" in md  # the paper's numbers beside ours
    assert Dataset.open(run / "dataset").check() == []
    assert len(Dataset.open(run / "dataset").episodes()) == 2 * PARTICIPANTS * TRIALS
    skill = load_skill(run / "models" / "p1_tmkt.npz")
    assert skill.state_model.n_components == 12 and skill.time_model.n_components == 16


def test_learn_and_imitate_from_the_command_line(run: Path, tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    model = tmp_path / "p2_rmkt.npz"
    assert main(["learn", str(run / "dataset"), "--participant", "2", "--modality", "rmkt",
                 "--out", str(model)]) == 0
    assert main(["imitate", "--model", str(model), "--out", str(tmp_path / "im")]) == 0
    assert "reached" in capsys.readouterr().out
    summary = json.loads((tmp_path / "im" / "imitation.json").read_text())
    assert summary["reached"] and abs(summary["final_position_m"] - summary["goal_m"]) <= 0.005


def test_a_damaged_model_is_refused_with_one_line(tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"PK\x03\x04 not a zip at all")
    assert main(["imitate", "--model", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and str(bad) in err


def test_the_recording_holds_the_learned_models_and_every_trial(run: Path) -> None:
    import rerun as rr

    reader = rr.chunk.RrdReader(run / "recording.rrd")
    (entry,) = reader.recordings()
    assert entry.recording_id == "modality-11"
    paths = set(reader.store().schema().entity_paths())
    for p in range(1, PARTICIPANTS + 1):
        for m in ("rmkt", "tmkt"):
            base = f"/learning/p{p}/{m}"
            for leaf in ("gmm/sigma1", "gmm/sigma2", "gmr/mean", "gmr/lower_2sigma",
                         "gmr/upper_2sigma", "demonstrations", "imitation"):
                assert f"{base}/{leaf}" in paths, f"{base}/{leaf}"
            for k in range(1, TRIALS + 1):  # each trial on its own entity path
                assert f"/demonstrations/p{p}/{m}/trial{k}/force_n" in paths
