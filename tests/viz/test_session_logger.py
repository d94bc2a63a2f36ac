"""One side's rows drawn: every tick to a file, a display rate to a viewer, lateness kept."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from telerehab.teleoperator.side import MASTER_COLUMNS
from telerehab.viz.protocol import SourceInfo
from telerehab.viz.rerun_sink import RerunSink
from telerehab.viz.session_logger import SessionLogger
from telerehab.viz.spec import parse_sink_spec

from .rrd import read_rrd


def _rows(n: int, late_tick: int, late_s: float) -> np.ndarray:
    table = np.zeros((n, len(MASTER_COLUMNS)))
    col = {c: i for i, c in enumerate(MASTER_COLUMNS)}
    tick = np.arange(n, dtype=float)
    table[:, col["tick"]] = tick
    table[:, col["time_s"]] = tick * 1e-3
    table[:, col["wall_time_s"]] = 1.8e9 + tick * 1e-3 + 2e-5 * (tick % 3)
    table[late_tick, col["wall_time_s"]] += late_s
    table[:, col["rendered_force_n"]] = np.sin(tick / 100.0)
    return table


@pytest.mark.parametrize(("signal_hz", "expected_rows"), [(0.0, 1000), (100.0, 100)])
def test_rows_at_the_signal_rate_and_the_worst_lateness_kept(
    tmp_path: Path, signal_hz: float, expected_rows: int
) -> None:
    info = SourceInfo(role="master", columns=MASTER_COLUMNS, period_s=1e-3, clock="realtime",
                      device_workspace_m=(-0.1, 0.3))
    with RerunSink(parse_sink_spec(f"save={tmp_path}/m.rrd"), app_id="telerehab",
                   recording_id="sl", role="master") as sink:
        logger = SessionLogger(sink, info, signal_hz=signal_hz, flush_s=0.0)
        rows = _rows(1000, late_tick=437, late_s=3e-3)
        for part in np.split(rows, [433, 438, 605]):  # blocks that split windows of 10 ticks
            logger.add_rows(part)
            logger.flush()
        logger.flush(force=True)
    e = read_rrd(tmp_path / "m.rrd").entities
    force = e["master/signals/rendered_force_n"]
    assert force.rows == expected_rows
    step = 1000 // expected_rows
    assert force.index["tick"] == list(range(0, 1000, step))
    np.testing.assert_array_equal(np.concatenate(force.components["Scalars:scalars"]),
                                  np.sin(np.arange(0, 1000, step) / 100.0))
    late = np.concatenate(e["master/loop/lateness_ms"].components["Scalars:scalars"])
    assert late.size == expected_rows
    worst = int(np.argmax(late))
    assert e["master/loop/lateness_ms"].index["tick"][worst] == 437 // step * step
    np.testing.assert_allclose(late[worst], 3.0, atol=0.05)
    assert np.sort(late)[-2] < 0.05  # only the late tick (the rest: 0–20 µs of jitter)
    # The device is drawn at 30 Hz of simulated time whatever the signal rate.
    assert e["master/device/handle"].rows == len(range(0, 1000, 33))
