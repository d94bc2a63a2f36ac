"""Visualisation off: the null sink accepts everything, keeps nothing, and rerun is not loaded."""

from __future__ import annotations

import subprocess
import sys

import numpy as np

from telerehab.viz import NullSink, Sink, open_sink


def test_off_gives_a_null_sink_that_takes_every_call() -> None:
    sink = open_sink("off", app_id="telerehab", recording_id="r", role="test")
    assert isinstance(sink, NullSink) and isinstance(sink, Sink)
    t = np.arange(5) * 1e-3
    with sink as s:
        s.log_signals("a", {"x_m": t}, time_s=t, tick=np.arange(5), wall_time_s=t)
        s.log_demonstrations("b", [(t, t)])
        s.log_gmm("c", np.zeros((1, 2)), np.eye(2)[None])
        s.log_gmr_band("d", t, t, t)
        s.log_gmr_query("e", t, t, t, time_s=t)
        s.log_text("f", "hello", time_s=0.0)
    sink.close()  # idempotent


def test_importing_viz_and_opening_off_does_not_import_rerun() -> None:
    code = (
        "import sys\n"
        "from telerehab.viz import open_sink\n"
        "open_sink('off', app_id='a', recording_id='r', role='x').close()\n"
        "import telerehab.process\n"
        "print('rerun' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=60)
    assert out.stdout.strip() == "False", out.stderr
