"""Replaying a recorded operator: force interpolation, motion through a stiff hand, validation."""

from pathlib import Path

import numpy as np
import pytest

from telerehab.config.master import ReplayConfig
from telerehab.errors import ConfigError, DatasetError
from telerehab.teleoperator.operators.base import OperatorView
from telerehab.teleoperator.operators.replay import Recording, ReplayOperator, load_recording


def view(t: float, x: float = 0.0, v: float = 0.0) -> OperatorView:
    return OperatorView(t, x, v, None)


def test_force_replay_interpolates_and_is_zero_outside() -> None:
    rec = Recording(np.array([1.0, 2.0, 4.0]), np.array([0.0, 10.0, -2.0]), "force")
    op = ReplayOperator(rec, ReplayConfig(kind="force"))
    for t, expected in ((0.5, 0.0), (1.0, 0.0), (1.5, 5.0), (2.0, 10.0), (3.0, 4.0),
                        (4.0, -2.0), (4.5, 0.0)):
        assert op.hand_force_n(view(t)) == pytest.approx(expected, abs=1e-12)
    t = np.linspace(1.0, 4.0, 301)
    np.testing.assert_allclose([op.hand_force_n(view(x)) for x in t],
                               np.interp(t, rec.t_s, rec.values), atol=1e-12)


def test_force_replay_is_clipped() -> None:
    rec = Recording(np.array([0.0, 1.0]), np.array([100.0, -100.0]), "force")
    op = ReplayOperator(rec, ReplayConfig(kind="force", max_force_n=40.0))
    assert op.hand_force_n(view(0.0)) == 40.0
    assert op.hand_force_n(view(1.0)) == -40.0


def test_motion_replay_is_a_pd_spring_to_the_recorded_path() -> None:
    rec = Recording(np.array([0.0, 2.0]), np.array([0.0, 0.2]), "motion")
    cfg = ReplayConfig(kind="motion", stiffness_n_m=1000.0, damping_n_s_m=50.0)
    op = ReplayOperator(rec, cfg)
    # at t = 1 s the recorded hand is at 0.1 m moving at 0.1 m/s
    assert op.hand_force_n(view(1.0, 0.08, 0.05)) == pytest.approx(1000 * 0.02 + 50 * 0.05)
    # after the recording the hand holds the last position at rest
    assert op.hand_force_n(view(5.0, 0.19, 0.01)) == pytest.approx(1000 * 0.01 - 50 * 0.01)


def test_motion_replay_drives_a_handle_along_the_recording() -> None:
    t_rec = np.linspace(0.0, 3.0, 31)
    x_rec = 0.25 * (1 - np.cos(np.pi * t_rec / 3.0)) / 2
    op = ReplayOperator(Recording(t_rec, x_rec, "motion"), ReplayConfig(kind="motion"))
    dt, x, v, err = 0.001, 0.0, 0.0, []
    for k in range(4000):
        f = op.hand_force_n(view(k * dt, x, v))
        v += dt * (f - 80.0 * v) / 5.0  # an RMKT-like handle: 5 kg, 80 N·s/m
        x += dt * v
        err.append(x - float(np.interp(k * dt, t_rec, x_rec)))
    assert max(abs(e) for e in err) < 0.01
    assert x == pytest.approx(0.25, abs=1e-3)


@pytest.mark.parametrize(
    ("t", "x", "match"),
    [
        ([0.0, 1.0, 1.0], [0.0, 1.0, 2.0], r"strictly increasing; t_s\[1\] = 1.0, t_s\[2\] = 1.0"),
        ([0.0, 2.0, 1.0], [0.0, 1.0, 2.0], "strictly increasing"),
        ([0.0, 1.0], [0.0, 1.0, 2.0], "t_s has 2 samples but force_n has 3"),
        ([0.0, float("nan")], [0.0, 1.0], r"t_s\[1\] = nan: must be finite"),
        ([0.0, 1.0], [0.0, float("inf")], r"force_n\[1\] = inf: must be finite"),
        ([0.0], [0.0], "at least 2 samples"),
        ([[0.0, 1.0]], [[0.0, 1.0]], "must be 1-D"),
    ],
)
def test_bad_recordings_are_rejected(t: list[float], x: list[float], match: str) -> None:
    with pytest.raises(DatasetError, match=match):
        Recording(np.array(t), np.array(x), "force", "rec.npz")


def test_kind_must_match_the_config() -> None:
    rec = Recording(np.array([0.0, 1.0]), np.array([0.0, 0.1]), "motion")
    with pytest.raises(ConfigError, match="replay.kind = 'force'"):
        ReplayOperator(rec, ReplayConfig(kind="force"))


def test_load_recording_reads_npz_and_names_what_is_wrong(tmp_path: Path) -> None:
    good = tmp_path / "demo.npz"
    np.savez(good, t_s=np.array([0.0, 1.0, 2.0]), force_n=np.array([0.0, 5.0, 0.0]))
    rec = load_recording(good, "force")
    assert rec.kind == "force" and rec.source == str(good)
    np.testing.assert_array_equal(rec.values, [0.0, 5.0, 0.0])
    with pytest.raises(DatasetError, match=r"no array 'position_m' for a motion replay; it has"):
        load_recording(good, "motion")
    with pytest.raises(DatasetError, match="recording not found"):
        load_recording(tmp_path / "missing.npz", "force")
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip")
    with pytest.raises(DatasetError, match="junk.npz: not a readable .npz archive"):
        load_recording(junk, "force")
    bad = tmp_path / "bad.npz"
    np.savez(bad, t_s=np.array([0.0, 0.0]), force_n=np.array([0.0, 1.0]))
    with pytest.raises(DatasetError, match="bad.npz: t_s must be strictly increasing"):
        load_recording(bad, "force")
