"""A skill learned from demonstrations saves, loads, and refuses damaged files by name."""

import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

from telerehab.errors import ModelFileError
from telerehab.learning.errors import TrainingDataError
from telerehab.learning.skill import (
    LearnConfig,
    Skill,
    demonstration_from_arrays,
    learn_skill,
    load_skill,
    save_skill,
    time_model_path,
)

CFG = LearnConfig(n_components_state=6, n_components_time=6, restarts=1)


def minimum_jerk(rng: np.random.Generator, goal_m: float) -> tuple[np.ndarray, ...]:
    """A rest, a noisy minimum-jerk opening to ``goal_m`` and a rest, sampled at 1 kHz."""
    t = np.arange(0.0, 8.0, 1e-3)
    tau = np.clip((t - 1.0) / 5.0, 0.0, 1.0)
    x = goal_m * (10 * tau**3 - 15 * tau**4 + 6 * tau**5)
    v = np.gradient(x, t) + rng.normal(0.0, 0.002, t.size) * (tau > 0) * (tau < 1)
    return t, x, v


@pytest.fixture(scope="module")
def skill() -> Skill:
    rng = np.random.default_rng(3)
    demos = [
        demonstration_from_arrays(*minimum_jerk(rng, g), CFG, source=f"demo{i}")
        for i, g in enumerate((0.248, 0.25, 0.252))
    ]
    return learn_skill(demos, CFG, metadata={"participant": 1})


def test_rest_is_cut_and_the_goal_is_the_last_recorded_position() -> None:
    t, x, v = minimum_jerk(np.random.default_rng(0), 0.25)
    demo = demonstration_from_arrays(t, x, v, CFG)
    assert demo.time_s[0] == 0.0 and demo.position_m[0] < 0.01
    assert 400 <= demo.position_m.size <= 501  # 5 s of motion at 100 Hz: the 3 s of rest cut
    assert demo.final_m == pytest.approx(0.25)


def test_the_policy_goal_is_the_mean_final_position(skill: Skill) -> None:
    assert skill.policy.goal_m == pytest.approx(0.25, abs=1e-9)
    assert skill.state_model.dim_names == ("position", "velocity")
    assert skill.time_model.dim_names == ("time", "position")


def test_a_skill_round_trips_through_its_files(tmp_path: Path, skill: Skill) -> None:
    path = save_skill(tmp_path / "p1.npz", skill)
    assert time_model_path(path).name == "p1.time.npz" and time_model_path(path).exists()
    loaded = load_skill(path)
    np.testing.assert_array_equal(loaded.state_model.means, skill.state_model.means)
    np.testing.assert_array_equal(loaded.time_model.covariances, skill.time_model.covariances)
    assert loaded.policy_parameters() == skill.policy_parameters()
    assert loaded.metadata["participant"] == 1
    xs = np.linspace(0.0, 0.26, 50)
    np.testing.assert_array_equal(loaded.policy.velocity_batch(xs), skill.policy.velocity_batch(xs))


def _rewrite_metadata(path: Path, change: dict[str, object]) -> None:
    with np.load(path, allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    meta = json.loads(str(arrays["metadata"][0]))
    for key, value in change.items():
        if value is None:
            meta.pop(key, None)
        else:
            meta[key] = value
    arrays["metadata"] = np.array([json.dumps(meta)])
    np.savez(path, **arrays)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"kind": "telerehab.other"}, "metadata kind"),
        ({"skill_version": 99}, "skill_version 99"),
        ({"policy": None}, "no 'policy'"),
        ({"policy": {"goal_m": "far"}}, "policy.goal_m"),
        ({"time_model_file": "../elsewhere.npz"}, "time_model_file"),
        ({"ood_log_marginal": None}, "ood_log_marginal"),
    ],
)
def test_bad_skill_metadata_is_refused_naming_the_file(
    tmp_path: Path, skill: Skill, change: dict[str, object], message: str
) -> None:
    path = save_skill(tmp_path / "m.npz", skill)
    _rewrite_metadata(path, change)
    with pytest.raises(ModelFileError, match=message) as err:
        load_skill(path)
    assert str(path) in str(err.value)


def test_a_truncated_or_missing_time_model_is_refused(tmp_path: Path, skill: Skill) -> None:
    path = save_skill(tmp_path / "m.npz", skill)
    tpath = time_model_path(path)
    tpath.write_bytes(tpath.read_bytes()[:200])
    with pytest.raises(ModelFileError) as err:
        load_skill(path)
    assert str(tpath) in str(err.value)
    tpath.unlink()
    with pytest.raises(ModelFileError, match="m.time.npz"):
        load_skill(path)


def test_a_plain_gmm_file_is_not_a_skill(tmp_path: Path, skill: Skill) -> None:
    path = save_skill(tmp_path / "m.npz", skill)
    with pytest.raises(ModelFileError, match="expected 'telerehab.skill'"):
        load_skill(time_model_path(path))
    assert zipfile.is_zipfile(path)


def test_demonstrations_without_motion_are_refused() -> None:
    t = np.arange(0.0, 1.0, 1e-3)
    with pytest.raises(TrainingDataError, match="never moves"):
        demonstration_from_arrays(t, np.zeros_like(t), np.zeros_like(t), CFG, source="still")
    with pytest.raises(TrainingDataError, match="no demonstrations"):
        learn_skill([], CFG)
