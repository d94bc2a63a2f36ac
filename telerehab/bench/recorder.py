"""Recorder cost benchmark: append_row and chunk hand-off against a plain numpy row write."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from telerehab.data.dataset import Dataset
from telerehab.data.meta import EpisodeMeta

BenchValue = float | int


def _percentiles_us(ns: NDArray[Any]) -> tuple[float, float, float]:
    """(median, p99, max) of durations given in [ns], in [µs]."""
    if ns.size == 0:
        return 0.0, 0.0, 0.0
    med, p99 = np.percentile(ns, [50.0, 99.0])
    return float(med) / 1e3, float(p99) / 1e3, float(ns.max()) / 1e3


def _sleep_until(deadline_s: float) -> None:
    delay_s = deadline_s - time.perf_counter()
    if delay_s > 0:
        time.sleep(delay_s)


def run_recorder_bench(
    folder: Path | None = None,
    *,
    rows: int = 20_000,
    n_columns: int = 20,
    control_period_s: float = 1e-3,
    paced: bool = False,
) -> dict[str, BenchValue]:
    """Time every ``append_row`` of one episode and the writer thread's flushes.

    Args:
        folder: where to create the benchmark dataset (default: a temporary folder, removed).
        rows: rows to record.
        n_columns: columns per row (the first two are ``tick`` and ``time_s``).
        control_period_s: the row period [s]; chunks are 0.25 s of rows.
        paced: wait for each row's deadline (a real 1/period Hz loop) instead of full speed.

    Returns:
        Figures in [µs] unless the key says otherwise: ``append_us_*`` (calls that only write
        the row), ``handoff_us_*`` (calls that also hand a chunk to the writer),
        ``flush_us_*`` (the writer thread's write + fsync of one chunk, off the control
        thread), ``baseline_row_write_us_median`` (``buf[i] = row`` on a preallocated array,
        measured the same way, paced or not, in this run), ``finish_ms``, ``stalls``,
        ``chunk_rows``, ``chunk_bytes``.
    """
    columns = ("tick", "time_s", *(f"signal_{j:02d}_m" for j in range(n_columns - 2)))
    data = np.random.default_rng(0).standard_normal((rows, n_columns))
    data[:, 0] = np.arange(rows)
    data[:, 1] = np.arange(rows) * control_period_s
    values = [tuple(r) for r in data.tolist()]
    meta = EpisodeMeta(participant=0, modality="tmkt", trial=0, control_period_s=control_period_s,
                       seed=0, link_profile={}, config={"bench": True})

    clock = time.perf_counter_ns
    buf = np.zeros((250, n_columns))
    base_ns = np.empty(rows, dtype=np.int64)
    start_s = time.perf_counter()
    for i, row in enumerate(values):
        if paced:
            _sleep_until(start_s + i * control_period_s)
        t0 = clock()
        buf[i % 250] = row
        base_ns[i] = clock() - t0

    with tempfile.TemporaryDirectory(prefix="telerehab-bench-") as tmp:
        dataset = Dataset.create(Path(folder or tmp) / "bench-dataset", exist_ok=True)
        recorder = dataset.begin_episode(meta, columns)
        chunk = recorder.stats().chunk_rows
        call_ns = np.empty(rows, dtype=np.int64)
        start_s = time.perf_counter()
        for i, row in enumerate(values):
            if paced:
                _sleep_until(start_s + i * control_period_s)
            t0 = clock()
            recorder.append_row(row)
            call_ns[i] = clock() - t0
        t_finish = time.perf_counter()
        recorder.finish()
        finish_ms = 1e3 * (time.perf_counter() - t_finish)
        stats = recorder.stats()
    handoff = np.zeros(rows, dtype=bool)
    handoff[chunk - 1 :: chunk] = True
    a_med, a_p99, a_max = _percentiles_us(call_ns[~handoff])
    h_med, _, h_max = _percentiles_us(call_ns[handoff])
    f_med, _, f_max = _percentiles_us(np.asarray(stats.flush_s) * 1e9)
    b_med, _, _ = _percentiles_us(base_ns)
    return {
        "rows": rows,
        "columns": n_columns,
        "chunk_rows": chunk,
        "chunk_bytes": chunk * n_columns * 8,
        "append_us_median": a_med,
        "append_us_p99": a_p99,
        "append_us_max": a_max,
        "handoff_us_median": h_med,
        "handoff_us_max": h_max,
        "flush_us_median": f_med,
        "flush_us_max": f_max,
        "stalls": stats.stalls,
        "finish_ms": finish_ms,
        "baseline_row_write_us_median": b_med,
    }
