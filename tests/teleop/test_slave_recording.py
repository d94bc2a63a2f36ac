"""`telerehab slave --record`: a slave killed mid-demonstration; the next one recovers it."""

from __future__ import annotations

import json
import signal
import time
from pathlib import Path

import numpy as np
import pytest

from telerehab.data import Dataset
from telerehab.link.codec import decode_feedback
from telerehab.link.keys import feedback_key
from telerehab.link.messages import FeedbackFlags
from telerehab.robot.recording import RECORD_COLUMNS

from .procs import StreamWatch, free_port, session_name, start_side, write_configs

pytestmark = pytest.mark.integration

RECORDING = int(FeedbackFlags.RECORDING)
ROW_BYTES = 8 * len(RECORD_COLUMNS)


def _raw_rows(dataset: Path) -> int:
    """Rows on disk in the episode being recorded (0 if none yet)."""
    raws = list((dataset / "episodes").glob("*/signals.f64"))
    return raws[0].stat().st_size // ROW_BYTES if raws else 0


def test_a_killed_recording_slave_is_recovered_by_the_next_and_earlier_data_is_kept(
    tmp_path: Path,
) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    session = session_name("rec")
    slave_cfg, master_cfg = write_configs(tmp_path, session, listen=endpoint, connect=endpoint)
    dataset = tmp_path / "dataset"
    record = ["--record", str(dataset), "--participant", "4", "--duration-s", "60"]
    slave = start_side("slave", slave_cfg, tmp_path / "s1", record)
    watch = StreamWatch(endpoint, feedback_key(session))
    master = start_side("master", master_cfg, tmp_path / "m", ["--duration-s", "30"])
    second = None
    try:
        watch.wait_for(decode_feedback, lambda m: bool(m.flags & RECORDING), 40.0)
        deadline = time.monotonic() + 20.0
        while _raw_rows(dataset) < 500:  # two chunks of 250 rows fsync'd
            assert time.monotonic() < deadline, "the slave wrote no rows"
            time.sleep(0.01)
        slave.proc.send_signal(signal.SIGKILL)
        assert slave.proc.wait(10) == -signal.SIGKILL
        master.stop()
        watch.close()
        second = start_side("slave", slave_cfg, tmp_path / "s2", [*record[:4], "--duration-s", "1"])
        code, text = second.finish(60)
        assert code == 0, text
    finally:
        watch.close()
        master.stop()
        slave.stop()
        if second is not None:
            second.stop()
    assert "repaired at start: episode 000001: recovered" in text  # said by the restarted slave
    stats = json.loads((tmp_path / "s2" / "slave_stats.json").read_text())
    assert stats["record_repairs"][0].startswith("episode 000001: recovered")
    assert stats["recorded_episodes"] == []  # no master came to the restarted slave
    data = Dataset.open(dataset, recover=False)
    assert data.check() == []
    (info,) = data.episodes()
    assert info.status == "recovered" and info.rows >= 500
    assert info.meta.participant == 4 and info.meta.modality == "tmkt"
    episode = data.load(info.episode_id)
    assert np.all(np.diff(episode.time_s) > 0)
    assert episode.column("hold")[0] == 0.0  # it begins when the slave engaged the master
    index = json.loads((dataset / "index.json").read_text())["episodes"]
    assert [e["status"] for e in index] == ["recovered"]
