"""The modality statistics against scipy and hand-computed values, and the rest cut at the goal."""

import math
from typing import Any

import numpy as np
import pytest
from scipy import stats

from telerehab.errors import ConfigError
from telerehab.experiments import modality_stats as ms
from telerehab.experiments.modality import (
    PAPER_RATIO,
    build_seeds_report,
    parse_seeds,
    seed_effect,
)
from telerehab.learning.skill import LearnConfig, demonstration_from_arrays


def test_hedges_g_of_two_known_samples() -> None:
    # d = (4.5 - 2.5) / sqrt(5/3); J(6) = Γ(3) / (sqrt(3) Γ(2.5)) = 2 / (sqrt(3) · 0.75 sqrt(π))
    j = 2.0 / (math.sqrt(3.0) * 0.75 * math.sqrt(math.pi))
    expected = j * 2.0 / math.sqrt(5.0 / 3.0)
    assert ms.hedges_g([1, 2, 3, 4], [3, 4, 5, 6]) == pytest.approx(expected, rel=1e-12)
    assert ms.hedges_g([3, 4, 5, 6], [1, 2, 3, 4]) == pytest.approx(-expected, rel=1e-12)
    # unequal sizes: the common approximation J ≈ 1 - 3 / (4 df - 1) is within 0.2 %
    a, b = [2.0, 4.0, 9.0], [1.0, 7.0, 8.0, 12.0, 3.0]
    s_p = math.sqrt((2 * np.var(a, ddof=1) + 4 * np.var(b, ddof=1)) / 6)
    approx = (1 - 3 / (4 * 6 - 1)) * (np.mean(b) - np.mean(a)) / s_p
    assert ms.hedges_g(a, b) == pytest.approx(approx, rel=2e-3)
    assert math.isnan(ms.hedges_g([1, 1], [1, 1]))
    with pytest.raises(ConfigError):
        ms.hedges_g([1.0], [1.0, 2.0])


def test_the_t_interval_is_scipys_and_shrinks_with_more_seeds() -> None:
    rng = np.random.default_rng(5)
    x = rng.normal(2.0, 0.5, 10)
    lo, hi = ms.t_interval(x)
    ref = stats.t.interval(0.95, x.size - 1, loc=x.mean(), scale=stats.sem(x))
    assert (lo, hi) == pytest.approx(ref, rel=1e-12)
    widths = []
    for n in (3, 10, 40):
        sample = rng.normal(2.0, 0.5, n)
        a, b = ms.t_interval(sample)
        widths.append(b - a)
    assert widths[0] > widths[1] > widths[2]
    with pytest.raises(ConfigError):
        ms.t_interval([1.0])


def test_the_bootstrap_interval_is_seeded_and_near_scipys() -> None:
    x = np.random.default_rng(1).normal(2.0, 0.5, 10)
    lo, hi = ms.bootstrap_interval(x)
    assert (lo, hi) == ms.bootstrap_interval(x)  # the same bytes every time
    ref = stats.bootstrap((x,), np.mean, method="percentile", random_state=0).confidence_interval
    assert lo == pytest.approx(ref.low, abs=0.01) and hi == pytest.approx(ref.high, abs=0.01)
    assert lo < x.mean() < hi


def test_share_below_counts_the_finite_p_values() -> None:
    assert ms.share_below([0.01, 0.2, 0.04, None]) == pytest.approx(2 / 3)
    assert ms.share_below([None]) is None


def test_between_and_within_trial_variance_on_position_bins() -> None:
    x = np.linspace(0.0, 1.0, 1001)
    # trial k has velocity c_k + a square wave of amplitude 1 (variance 1 in every bin)
    wave = np.where((np.arange(x.size) % 2) == 0, 1.0, -1.0)
    offsets = [0.0, 2.0, 4.0]
    xs = [x] * 3
    vs = [c + wave for c in offsets]
    edges = ms.bin_edges(xs, bins=10)
    between, within = ms.between_within_variance(xs, vs, edges)
    assert between == pytest.approx(np.var(offsets, ddof=1), rel=1e-2)  # 4
    assert within == pytest.approx(1.0, rel=1e-2)
    # jitter alone raises within, not between
    b2, w2 = ms.between_within_variance(xs, [c + 3 * wave for c in offsets], edges)
    assert b2 == pytest.approx(between, rel=5e-2) and w2 == pytest.approx(9.0, rel=1e-2)
    b1, w1 = ms.between_within_variance([x], [wave], edges)
    assert math.isnan(b1) and w1 == pytest.approx(1.0, rel=1e-2)


def test_bins_lie_inside_every_trial() -> None:
    edges = ms.bin_edges([np.array([0.0, 0.8]), np.array([0.1, 1.0])], bins=7)
    assert edges[0] == 0.1 and edges[-1] == 0.8 and edges.size == 8
    with pytest.raises(ConfigError, match="share no position"):
        ms.bin_edges([np.array([0.0, 0.1]), np.array([0.2, 0.3])])


def test_imitation_rmse_against_the_demonstrations_mean() -> None:
    x = np.linspace(0.0, 0.25, 2000)
    profile = 0.1 * np.sin(np.pi * x / 0.25)
    demos_v = [profile + 0.01, profile - 0.01]  # mean: the profile
    edges = ms.bin_edges([x, x])
    assert ms.imitation_velocity_rmse([x, x], demos_v, x, profile, edges) == pytest.approx(
        0.0, abs=1e-12
    )
    assert ms.imitation_velocity_rmse(
        [x, x], demos_v, x, profile + 0.003, edges
    ) == pytest.approx(0.003, rel=1e-9)
    # an imitation covering half the travel is judged on that half
    half = x < 0.125
    assert ms.imitation_velocity_rmse(
        [x, x], demos_v, x[half], profile[half] - 0.002, edges
    ) == pytest.approx(0.002, rel=1e-9)


def _demo() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Rest 0.5 s, a 5 s minimum-jerk opening to 250 mm, 2.5 s at the goal: t, x, v, jitter."""
    dt = 0.001
    t = np.arange(0.0, 8.0, dt)
    tau = np.clip((t - 0.5) / 5.0, 0.0, 1.0)
    x = 0.25 * (10 * tau**3 - 15 * tau**4 + 6 * tau**5)
    v = 0.25 * (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / 5.0
    rng = np.random.default_rng(3)
    jitter = np.where(t > 5.5, 0.007 * rng.standard_normal(t.size), 0.0)  # 7 mm/s, TMKT-like
    return t, x, v, jitter


def _last_fast(v: np.ndarray, threshold: float = 0.002) -> int:
    """The old end of the cut: the last sample faster than the threshold."""
    return int(np.flatnonzero(np.abs(v) > threshold)[-1])


def test_the_rest_cut_removes_a_jittery_goal_tail() -> None:
    t, x, v, jitter = _demo()
    cfg = LearnConfig(sample_rate_hz=1000.0)
    t0 = t[np.flatnonzero(np.abs(v) > 0.002)[0]]
    assert 0.5 < t0 < 0.7  # the rest before the motion is cut ...
    jittery = demonstration_from_arrays(t, x, v + jitter, cfg)
    clean = demonstration_from_arrays(t, x, v, cfg)
    # ... and the rest at the goal too: the jittery demonstration ends where the clean one
    # does (its arrival, ~5.3 s), not at the end of the record as the old rule had it
    assert t[_last_fast(v + jitter)] > 7.9
    assert 5.2 < jittery.time_s[-1] + t0 < 5.5
    assert jittery.time_s[-1] == pytest.approx(clean.time_s[-1], abs=0.005)
    assert abs(jittery.position_m[-1] - x[-1]) <= cfg.goal_band_m
    assert jittery.final_m == x[-1]  # the goal is still the recorded last position
    assert abs(jittery.position_m.size - clean.position_m.size) <= 2  # no jitter kept
    assert np.abs(jittery.velocity_m_s[-10:]).max() < 0.0025
    # on a clean demonstration the arrival is the old end
    assert clean.time_s[-1] + t0 == pytest.approx(t[_last_fast(v)], abs=0.002)


def test_a_demonstration_that_never_arrives_keeps_its_motion() -> None:
    t = np.arange(0.0, 3.0, 0.001)
    v = np.full(t.size, 0.05)  # still moving at the end: no arrival
    demo = demonstration_from_arrays(t, 0.05 * t, v, LearnConfig(sample_rate_hz=1000.0))
    assert demo.position_m.size == t.size


def test_seeds_are_parsed_as_ranges_and_lists() -> None:
    assert parse_seeds("0-9") == tuple(range(10))
    assert parse_seeds("0,3,7") == (0, 3, 7)
    assert parse_seeds("0-2, 8") == (0, 1, 2, 8)
    for bad in ("3-1", "a", "1,1", "-2", ""):
        with pytest.raises(ConfigError, match="--seeds"):
            parse_seeds(bad)


def _fake_report(seed: int, rmkt: list[float], tmkt: list[float], p: float) -> dict[str, Any]:
    spread = {k: 1.0 + seed for k in ("ripple_mm_s", "between_trial_var", "within_trial_var",
                                       "imitation_velocity_rmse_mm_s")}
    return {
        "seed": seed, "participants": len(rmkt), "trials": 5, "all_reached": True,
        "t_test": {"variant": "Student"},
        "table": [{"modality": "rmkt", "var_mean": r} for r in rmkt]
        + [{"modality": "tmkt", "var_mean": t} for t in tmkt],
        "effect": seed_effect(rmkt, tmkt, p),
        "modalities": {"rmkt": spread, "tmkt": spread},
    }


def test_the_summary_over_seeds() -> None:
    reports = [
        _fake_report(0, [10, 20], [30, 50], 0.01),
        _fake_report(1, [10, 10], [20, 20], 0.2),
        _fake_report(2, [20, 20], [50, 70], 0.03),
    ]
    eff = build_seeds_report(reports)["effect"]
    ratios = [80 / 30, 2.0, 3.0]
    assert eff["ratios"] == pytest.approx(ratios)
    assert eff["ratio_mean"] == pytest.approx(np.mean(ratios))
    lo, hi = eff["ratio_ci95"]
    assert (lo, hi) == pytest.approx(ms.t_interval(ratios))
    assert eff["share_p_below_0_05"] == pytest.approx(2 / 3)
    assert eff["p_values"] == [0.01, 0.2, 0.03]
    assert eff["hedges_g"][0] == pytest.approx(ms.hedges_g([10, 20], [30, 50]))
    assert eff["paper_ratio"] == pytest.approx(2.3357, abs=1e-4) == PAPER_RATIO
    report = build_seeds_report(reports)
    assert report["modalities"]["tmkt"]["var_mean"] == pytest.approx(np.mean([40, 20, 60]))
    assert report["modalities"]["rmkt"]["ripple_mm_s"] == pytest.approx(2.0)
    one = build_seeds_report(reports[:1])["effect"]
    assert one["ratio_ci95"] is None and one["ratio_mean"] == pytest.approx(80 / 30)
