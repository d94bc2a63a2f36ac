"""Live streaming of a side: relay thread → worker process → recording, and a dead worker."""

from __future__ import annotations

import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from telerehab.config.master import MasterConfig
from telerehab.config.slave import SlaveConfig
from telerehab.robot.side import SlaveSide
from telerehab.teleoperator.build import build_operator
from telerehab.teleoperator.side import MasterSide
from telerehab.viz.live import LiveStream, master_source, slave_source
from telerehab.viz.spec import parse_sink_spec

from .rrd import read_rrd


def test_every_row_of_both_sides_reaches_one_recording(tmp_path: Path) -> None:
    scfg, mcfg = SlaveConfig(), MasterConfig()
    slave = SlaveSide(scfg, realtime=False, capacity_ticks=1500)
    master = MasterSide(mcfg, build_operator(mcfg), realtime=False, capacity_ticks=1500)
    live = LiveStream(parse_sink_spec(f"save={tmp_path}/{{role}}.rrd"), session_id="live-1",
                      label="pair")
    try:
        live.attach(slave_source(slave, scfg, "lockstep", lambda: 3),
                    master_source(master, mcfg, "lockstep"))
        start = time.monotonic()
        for tick in range(1500):
            slave.step(tick, tick * 1e-3, [])
            master.step(tick, tick * 1e-3, [])
            while time.monotonic() < start + 1e-3 * (tick + 1):
                time.sleep(1e-4)
    finally:
        live.close()
    rec = read_rrd(tmp_path / "pair.rrd")
    assert rec.recording_id == "live-1"
    e = rec.entities
    force = e["slave/signals/force_n"]
    assert force.rows == 1500 and force.index["tick"] == list(range(1500))
    np.testing.assert_array_equal(np.concatenate(force.components["Scalars:scalars"]),
                                  slave.table.column("force_n"))
    assert e["master/signals/rendered_force_n"].rows == 1500
    assert e["slave/signals/patient_force_n"].rows == 1500
    assert "slave/loop/lateness_ms" not in e  # lockstep: no wall-clock schedule to be late on
    # 1.5 s at 30 Hz: about 45 frames (fewer if this host is busy), all on the three timelines.
    frames = e["slave/world/link_s"].rows
    assert 10 <= frames <= 50
    assert e["slave/world/wrist_force"].rows == frames
    assert e["slave/world/link_s"].timelines == {"sim_time", "tick", "wall_time"}
    assert e["master/device/handle"].rows == len(range(0, 1500, 33))
    assert e["slave/link/sent_lost"].rows >= 1
    assert np.concatenate(e["slave/link/sent_lost"].components["Scalars:scalars"])[-1] == 3.0


def test_a_worker_that_cannot_start_stops_streaming_not_the_loop(tmp_path: Path) -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        web = taken.getsockname()[1]
        with socket.socket() as probe:
            probe.bind(("127.0.0.1", 0))
            grpc = probe.getsockname()[1]
        scfg = SlaveConfig()
        slave = SlaveSide(scfg, realtime=False, capacity_ticks=1000)  # later rows: dropped
        live = LiveStream(parse_sink_spec(f"serve={grpc},{web}"), session_id="dead", label="slave")
        live.attach(slave_source(slave, scfg, "lockstep"))
        tick = 0
        for _ in range(500):
            slave.step(tick, tick * 1e-3, [])
            tick += 1
        live._proc.wait(timeout=60)  # the worker finds the web port taken and exits
        for _ in range(2000):  # the loop goes on; the relay notices and stops writing
            slave.step(tick, tick * 1e-3, [])
            tick += 1
        deadline = time.monotonic() + 10.0
        while not live._dead and time.monotonic() < deadline:
            slave.step(tick, tick * 1e-3, [])
            tick += 1
        start = time.monotonic()
        live.close()
        assert time.monotonic() - start < 10.0
    assert live._proc.returncode == 2
    assert live._dead  # the relay saw the broken pipe and stopped writing


def test_spawn_without_a_display_fails_before_the_session_starts(tmp_path: Path) -> None:
    env = {"PATH": "/usr/bin:/bin", "HOME": str(tmp_path)}
    out = subprocess.run(
        [sys.executable, "-m", "telerehab.cli", "slave", "--duration-s", "1", "--rerun", "spawn"],
        capture_output=True, text=True, env=env, timeout=120,
    )
    assert out.returncode == 2
    assert "spawn" in out.stderr and "no display" in out.stderr
