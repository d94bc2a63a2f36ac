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
    means = {m: np.mean([r["var_mean"] for r in report["table"] if r["modality"] == m])
             for m in ("rmkt", "tmkt")}
    eff = report["effect"]
    assert eff["ratio"] == pytest.approx(means["tmkt"] / means["rmkt"], rel=1e-12)
    assert eff["p_value"] == tt["p_value"] and np.isfinite(eff["hedges_g"])
    assert np.sign(eff["hedges_g"]) == np.sign(means["tmkt"] - means["rmkt"])
    assert len(report["demonstrations"]) == 2 * PARTICIPANTS
    for m in ("rmkt", "tmkt"):
        summary = report["modalities"][m]
        for key in ("ripple_mm_s", "between_trial_var", "within_trial_var",
                    "imitation_velocity_rmse_mm_s"):
            assert summary[key] > 0.0, (m, key)
        # the imitation is a skill of the demonstrations: its velocity error on the position
        # grid is a fraction of the demonstrated speed (peak ~100 mm/s)
        assert summary["imitation_velocity_rmse_mm_s"] < 20.0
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


@pytest.fixture(scope="module")
def seeds_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("modality_seeds")
    code = main(["experiment", "modality", "--seeds", "1-2", "--participants", "2",
                 "--trials", "2", "--out", str(out / "many"), "--quiet"])
    assert code == 0
    code = main(["experiment", "modality", "--seed", "2", "--participants", "2",
                 "--trials", "2", "--out", str(out / "one"), "--rerun", "off", "--quiet"])
    assert code == 0
    return out


def test_several_seeds_give_the_statistics_over_seeds(seeds_run: Path) -> None:
    report = json.loads((seeds_run / "many" / "report.json").read_text())
    per_seed = [json.loads((seeds_run / "many" / f"seed00{s}" / "report.json").read_text())
                for s in (1, 2)]
    eff = report["effect"]
    assert report["seeds"] == [1, 2]
    assert eff["ratios"] == [r["effect"]["ratio"] for r in per_seed]
    assert eff["ratio_mean"] == pytest.approx(np.mean(eff["ratios"]))
    lo, hi = eff["ratio_ci95"]
    assert lo < eff["ratio_mean"] < hi and "t-interval" in eff["ratio_ci95_method"]
    assert eff["p_values"] == [r["t_test"]["p_value"] for r in per_seed]
    assert eff["hedges_g"] == [r["effect"]["hedges_g"] for r in per_seed]
    assert eff["share_p_below_0_05"] == sum(p < 0.05 for p in eff["p_values"]) / 2
    assert eff["paper_ratio"] == pytest.approx(498.9 / 213.6)
    for m in ("rmkt", "tmkt"):
        for key in ("ripple_mm_s", "between_trial_var", "within_trial_var",
                    "imitation_velocity_rmse_mm_s"):
            values = [r["modalities"][m][key] for r in per_seed]
            assert report["modalities"][m][key] == pytest.approx(np.mean(values)), (m, key)
    assert (seeds_run / "many" / "figures" / "effect_over_seeds.png").stat().st_size > 10_000
    assert "Hedges" in (seeds_run / "many" / "report.md").read_text()
    # the multi-seed default records nothing (one seed records by default)
    assert not (seeds_run / "many" / "seed001" / "recording.rrd").exists()


def test_a_seed_of_several_is_the_same_run_as_that_seed_alone(seeds_run: Path) -> None:
    alone = (seeds_run / "one" / "report.json").read_bytes()
    assert (seeds_run / "many" / "seed002" / "report.json").read_bytes() == alone


def test_seed_and_seeds_together_are_refused(tmp_path: Path) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["experiment", "modality", "--seed", "1", "--seeds", "1-2", "--out",
              str(tmp_path)])
    assert exc.value.code == 2


def test_bad_seeds_are_refused_with_one_line(tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["experiment", "modality", "--seeds", "3-1", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "--seeds" in err
