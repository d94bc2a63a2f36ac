import importlib
import json
from types import ModuleType

import pytest

from telerehab.bench.gmr import run_gmr_bench
from telerehab.cli import main

KEYS = {"single_query_us", "gmr_pkg_single_query_us", "batch_100k_ms", "fit_s", "targets_met"}


def test_bench_runs_small_and_reports_the_keys() -> None:
    # A smoke test of the benchmark's plumbing at toy sizes; timings are not asserted here
    # (tools/bench_gmr.py is the benchmark).
    r = run_gmr_bench(
        n_components=3, n_fit_points=2000, n_batch=1000, n_single=500, n_gmr_pkg_single=20
    )
    assert KEYS <= r.keys()
    assert isinstance(r["targets_met"], bool)
    assert r["single_query_us"] > 0 and r["fit_s"] > 0 and r["batch_100k_ms"] > 0
    if r["gmr_pkg_single_query_us"] is not None:
        assert r["gmr_pkg_max_abs_diff"] < 1e-10
    json.dumps(r)  # JSON-serialisable


def test_bench_gmr_without_scikit_learn_fails_with_one_line_naming_the_extra(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    real = importlib.import_module

    def no_sklearn(name: str, package: str | None = None) -> ModuleType:
        if name.startswith("sklearn"):
            raise ImportError(f"No module named {name!r}")
        return real(name, package)

    monkeypatch.setattr(importlib, "import_module", no_sklearn)
    assert main(["bench", "gmr"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pip install -e '.[bench]'" in err[0]
