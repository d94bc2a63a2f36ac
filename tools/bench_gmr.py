"""Benchmark GMM fit and GMR queries against the gmr package; the last line is one JSON object."""

import json
import logging
import sys

from telerehab.bench.gmr import (
    TARGET_BATCH_100K_MS,
    TARGET_FIT_S,
    TARGET_SINGLE_QUERY_US,
    run_gmr_bench,
)


def main() -> int:
    logging.basicConfig(level=logging.WARNING)
    r = run_gmr_bench()
    pkg = r["gmr_pkg_single_query_us"]
    print(
        f"single query, mean+variance, 1-D in/out, K={r['fit_components']}: "
        f"{r['single_query_us']} µs (target ≤ {TARGET_SINGLE_QUERY_US}); gmr package: "
        f"{'not installed' if pkg is None else f'{pkg} µs'}"
        + ("" if pkg is None else f", max |Δ| {r['gmr_pkg_max_abs_diff']:.2e}")
    )
    print(
        f"batch of {r['batch_queries']} queries with variances: {r['batch_100k_ms']} ms "
        f"(target ≤ {TARGET_BATCH_100K_MS})"
    )
    print(
        f"fit K={r['fit_components']} on {r['fit_points']}×2: {r['fit_s']} s "
        f"(target ≤ {TARGET_FIT_S}), {r['fit_em_steps']} EM steps, converged={r['fit_converged']}, "
        f"mean log-likelihood {r['fit_mean_log_likelihood']}; scikit-learn defaults: "
        f"{r['sklearn_fit_s']} s, mean log-likelihood {r['sklearn_mean_log_likelihood']}"
    )
    print(json.dumps(r))
    return 0


if __name__ == "__main__":
    sys.exit(main())
