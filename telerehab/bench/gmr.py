"""GMM/GMR speed benchmark against the ``gmr`` package and scikit-learn, measured in one run."""

from __future__ import annotations

import importlib
import statistics
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from telerehab.errors import ConfigError
from telerehab.learning.encodings import state_based
from telerehab.learning.gaussian_mixture import GaussianMixtureModel
from telerehab.learning.gmm_fit import fit_gmm_detailed
from telerehab.learning.gmr import GMR
from telerehab.learning.synthetic import minimum_jerk_demos

TARGET_SINGLE_QUERY_US = 15.0
TARGET_BATCH_100K_MS = 60.0
TARGET_FIT_S = 1.5

BenchValue = float | int | bool | str | None


def _bench_data(rng: np.random.Generator, n_points: int) -> NDArray[np.float64]:
    """[position, velocity] rows of 1 kHz minimum-jerk demonstrations, shape (n_points, 2)."""
    n_demos = 5
    duration_s = max(n_points / (n_demos * 1000.0), 0.5) + 0.5
    demos = minimum_jerk_demos(
        rng, n_demos=n_demos, duration_s=duration_s, duration_spread_s=0.25, rate_hz=1000.0
    )
    data = state_based(demos.positions_m, demos.velocities_m_s).data
    return data[rng.permutation(data.shape[0])[:n_points]]


def _median_call_us(fn: Any, queries: list[float], group: int) -> float:
    """Median per-call time in [µs] over groups of ``group`` consecutive calls."""
    for x in queries[: min(len(queries), 200)]:
        fn(x)  # warm-up
    per_call = []
    for lo in range(0, len(queries) - group + 1, group):
        chunk = queries[lo : lo + group]
        t0 = time.perf_counter_ns()
        for x in chunk:
            fn(x)
        per_call.append((time.perf_counter_ns() - t0) / group / 1e3)
    return statistics.median(per_call)


def _gmr_package_single(
    model: GaussianMixtureModel, queries: list[float], ours: GMR
) -> tuple[float | None, float | None]:
    """Median µs per single query (mean + variance) of the ``gmr`` package, and max |Δ| to ours."""
    try:
        gmr_pkg = importlib.import_module("gmr")
    except ImportError:
        return None, None
    ref = gmr_pkg.GMM(
        n_components=model.n_components,
        priors=model.priors,
        means=model.means,
        covariances=model.covariances,
    )

    def one(x: float) -> tuple[float, float]:
        mvn = ref.condition([0], np.array([x])).to_mvn()
        return float(mvn.mean[0]), float(mvn.covariance[0, 0])

    us = _median_call_us(one, queries, 10)
    diff = 0.0
    for x in queries[:200]:
        m_ref, v_ref = one(x)
        m, v = ours.predict_one(x)
        diff = max(diff, abs(m - m_ref), abs(v - v_ref))
    return us, diff


def run_gmr_bench(
    *,
    seed: int = 0,
    n_components: int = 12,
    n_fit_points: int = 50_000,
    n_batch: int = 100_000,
    n_single: int = 20_000,
    n_gmr_pkg_single: int = 300,
) -> dict[str, BenchValue]:
    """Measure fit, single-query and batch speed; compare with ``gmr`` and scikit-learn.

    Data: [position, velocity] of five 1 kHz minimum-jerk reaches to slightly different
    goals, the seed-003 encoding. Figures:

    - ``single_query_us``: median time of one :meth:`GMR.predict_one` (mean + variance,
      1-D in / out, K components) in [µs]; ``gmr_pkg_single_query_us`` the same query with
      ``gmr.GMM.condition(...).to_mvn()`` (``None`` when the package is not installed) and
      ``gmr_pkg_max_abs_diff`` the largest difference between the two answers;
    - ``batch_100k_ms``: median of 5 calls of :meth:`GMR.predict` on ``n_batch`` queries with
      variances, in [ms];
    - ``fit_s``: :func:`fit_gmm_detailed` with its defaults (3 restarts, tol_rel 1e-6) in [s];
      ``sklearn_fit_s`` scikit-learn's ``GaussianMixture`` (its defaults, tol 1e-3 absolute)
      on the same data, with its mean log-likelihood beside ours;
    - ``targets_met``: single ≤ 15 µs, batch ≤ 60 ms and fit ≤ 1.5 s.

    Args:
        seed: seed of the data and fit generator.
        n_components: K.
        n_fit_points: training points.
        n_batch: queries in the batch figure.
        n_single: single queries timed (in groups of 100).
        n_gmr_pkg_single: single queries timed for the ``gmr`` package (about 1 ms each).

    Returns:
        The figures, JSON-serialisable.

    Raises:
        ConfigError: scikit-learn (the ``bench`` extra) is not installed.
    """
    try:  # an optional dependency of the benchmark only, so imported here
        mixture = importlib.import_module("sklearn.mixture")
    except ImportError:
        raise ConfigError(
            "the GMR benchmark compares against scikit-learn, which is not installed: "
            "pip install -e '.[bench]'"
        ) from None
    rng = np.random.default_rng(seed)
    data = _bench_data(rng, n_fit_points)

    t0 = time.perf_counter()
    fit = fit_gmm_detailed(
        data, n_components, rng, dim_names=("position", "velocity"), units=("m", "m/s")
    )
    fit_s = time.perf_counter() - t0

    t0 = time.perf_counter()
    sk = mixture.GaussianMixture(n_components, random_state=seed).fit(data)
    sk_fit_s = time.perf_counter() - t0
    sk_ll = float(sk.score(data))

    model = fit.model
    gmr = GMR.from_names(model, ["position"], ["velocity"])
    lo, hi = float(data[:, 0].min()), float(data[:, 0].max())
    queries = rng.uniform(lo, hi, size=n_single).tolist()
    single_us = _median_call_us(gmr.predict_one, queries, 100)
    pkg_us, pkg_diff = _gmr_package_single(model, queries[:n_gmr_pkg_single], gmr)

    batch = rng.uniform(lo, hi, size=(n_batch, 1))
    gmr.predict(batch[:1000])  # warm-up
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        gmr.predict(batch)
        times.append((time.perf_counter() - t0) * 1e3)
    batch_ms = statistics.median(times)

    met = single_us <= TARGET_SINGLE_QUERY_US and batch_ms <= TARGET_BATCH_100K_MS
    met = met and fit_s <= TARGET_FIT_S
    return {
        "single_query_us": round(single_us, 3),
        "gmr_pkg_single_query_us": None if pkg_us is None else round(pkg_us, 1),
        "gmr_pkg_max_abs_diff": pkg_diff,
        "batch_100k_ms": round(batch_ms, 2),
        "batch_queries": n_batch,
        "fit_s": round(fit_s, 3),
        "fit_points": int(data.shape[0]),
        "fit_components": n_components,
        "fit_em_steps": fit.n_iter,
        "fit_converged": fit.converged,
        "fit_mean_log_likelihood": round(fit.mean_log_likelihood, 6),
        "sklearn_fit_s": round(sk_fit_s, 3),
        "sklearn_mean_log_likelihood": round(sk_ll, 6),
        "targets_met": bool(met),
    }
