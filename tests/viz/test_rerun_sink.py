"""The Rerun sink writes what it is given: read back from a saved file with Rerun's reader."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from telerehab.errors import ConfigError
from telerehab.viz import Sink, open_sink

from .rrd import read_rrd

TIMELINES = {"sim_time", "tick", "wall_time"}


def _save(tmp_path: Path, name: str = "unit") -> tuple[Path, Sink]:
    path = tmp_path / "{role}.rrd"
    sink = open_sink(f"save={path}", app_id="telerehab", recording_id="rec-unit", role=name)
    return tmp_path / f"{name}.rrd", sink


def test_signals_one_series_per_column_on_three_timelines(tmp_path: Path) -> None:
    path, sink = _save(tmp_path)
    n = 1500
    t = np.arange(n) * 1e-3
    force = np.sin(2 * np.pi * t)
    with sink:
        sink.log_signals("slave/signals", {"force_n": force, "s_m": t * 0.1},
                         time_s=t, tick=np.arange(n), wall_time_s=1.8e9 + t)
        sink.log_signals("slave/signals", {"force_n": force[:10]},
                         time_s=t[:10] + 2.0, tick=np.arange(10) + n)
    rec = read_rrd(path)
    assert (rec.application_id, rec.recording_id, rec.blueprints) == ("telerehab", "rec-unit", 1)
    f = rec.entities["slave/signals/force_n"]
    assert f.rows == n + 10
    assert f.timelines == TIMELINES
    np.testing.assert_allclose(np.concatenate(f.components["Scalars:scalars"]),
                               np.concatenate([force, force[:10]]), rtol=0, atol=0)
    assert f.index["tick"] == list(range(n + 10))
    assert f.static_components["SeriesLines:names"] == [["force_n"]]
    assert rec.entities["slave/signals/s_m"].rows == n


def test_gmm_ellipses_are_the_2d_chi2_regions_at_1_and_2_sigma(tmp_path: Path) -> None:
    path, sink = _save(tmp_path)
    means = np.array([[0.05, 0.10], [0.20, -0.02]])  # [m, m/s]
    covs = np.array([[[4e-4, 1e-4], [1e-4, 2e-4]], [[1e-4, -5e-5], [-5e-5, 9e-4]]])
    with sink:
        sink.log_gmm("learning/gmm", means, covs)
    rec = read_rrd(path)
    for n_sigma in (1, 2):
        strips = rec.entities[f"learning/gmm/sigma{n_sigma}"].static_components[
            "LineStrips2D:strips"][0]
        assert len(strips) == 2
        # P(|N(0,1)| ≤ n) = erf(n/√2) = P(χ²₂ ≤ ρ²) = 1 − exp(−ρ²/2)  →  ρ² = −2 ln(1 − erf(n/√2))
        rho2 = -2.0 * math.log1p(-math.erf(n_sigma / math.sqrt(2.0)))
        for k, strip in enumerate(strips):
            pts = np.array(strip, dtype=np.float64) / 1e3  # drawn in mm and mm/s
            d = pts - means[k]
            m2 = np.einsum("ni,ij,nj->n", d, np.linalg.inv(covs[k]), d)
            np.testing.assert_allclose(m2, rho2, rtol=2e-4)
    assert math.isclose(-2.0 * math.log1p(-math.erf(2 / math.sqrt(2))), 2.486**2, rel_tol=1e-3)
    centres = rec.entities["learning/gmm/means"].static_components["Points2D:positions"][0]
    np.testing.assert_allclose(np.array(centres) / 1e3, means, rtol=1e-6)


def test_gmr_band_is_mean_plus_minus_two_sigma(tmp_path: Path) -> None:
    path, sink = _save(tmp_path)
    x = np.linspace(0.0, 0.25, 50)
    mean = 0.1 * np.sin(x * 10)
    var = (0.01 + 0.02 * x) ** 2
    with sink:
        sink.log_gmr_band("learning/gmr", x, mean, var)
        sink.log_demonstrations("learning/demos", [(x, mean), (x[:20], mean[:20])])
    rec = read_rrd(path)

    def strip(name: str) -> np.ndarray:
        return np.array(
            rec.entities[f"learning/gmr/{name}"].static_components["LineStrips2D:strips"][0][0]
        )

    mid, up, low = strip("mean"), strip("upper_2sigma"), strip("lower_2sigma")
    np.testing.assert_allclose(mid[:, 0], x * 1e3, rtol=1e-6)
    np.testing.assert_allclose(up[:, 1] - mid[:, 1], 2e3 * np.sqrt(var), rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(mid[:, 1] - low[:, 1], 2e3 * np.sqrt(var), rtol=1e-4, atol=1e-4)
    demos = rec.entities["learning/demos"].static_components["LineStrips2D:strips"][0]
    assert [len(d) for d in demos] == [50, 20]


def test_gmr_queries_and_events_are_on_the_timelines(tmp_path: Path) -> None:
    path, sink = _save(tmp_path)
    t = np.arange(30) * 0.01
    with sink:
        sink.log_gmr_query("learning/query", t, 0.1 + t, np.full(30, 1e-4),
                           time_s=t, tick=np.arange(30))
        sink.log_text("slave/events", "safe hold (watchdog)", level="WARN", time_s=0.2,
                      tick=200, wall_time_s=1.8e9)
    rec = read_rrd(path)
    assert rec.entities["learning/query/point"].rows == 30
    assert rec.entities["learning/query/bar_2sigma"].timelines == {"sim_time", "tick"}
    np.testing.assert_allclose(np.concatenate(
        rec.entities["learning/query/std"].components["Scalars:scalars"]), 0.01, rtol=1e-12)
    events = rec.entities["slave/events"]
    assert events.timelines == TIMELINES
    assert events.components["TextLog:text"] == [["safe hold (watchdog)"]]


def test_bad_shapes_raise_config_errors_and_close_is_idempotent(tmp_path: Path) -> None:
    path, sink = _save(tmp_path)
    t = np.arange(4.0)
    with pytest.raises(ConfigError, match="need shape"):
        sink.log_signals("a", {"x": np.arange(3.0)}, time_s=t)
    with pytest.raises(ConfigError, match=r"means \(K, 2\)"):
        sink.log_gmm("g", np.zeros((2, 3)), np.zeros((2, 3, 3)))
    with pytest.raises(ConfigError, match="not positive definite"):
        sink.log_gmm("g", np.zeros((1, 2)), np.zeros((1, 2, 2)))
    with pytest.raises(ConfigError, match="negative"):
        sink.log_gmr_band("b", t, t, -t)
    sink.close()
    sink.close()
    assert read_rrd(path).recording_id == "rec-unit"
