"""A real two-process session streaming to Rerun files: read back with Rerun's own reader."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tests.teleop.procs import free_port, session_name, start_side, write_configs

from .rrd import read_rrd

pytestmark = pytest.mark.integration

TIMELINES = {"sim_time", "tick", "wall_time"}
SLAVE_S, MASTER_S = 5.0, 3.0


def test_both_processes_save_one_recording_with_every_tick(tmp_path: Path) -> None:
    port = free_port()
    session = session_name("viz")
    endpoint = f"tcp/127.0.0.1:{port}"
    slave_cfg, master_cfg = write_configs(tmp_path, session, listen=endpoint, connect=endpoint)
    out = tmp_path / "run"
    rerun = ["--rerun", f"save={tmp_path}/rrd/{{role}}.rrd"]
    common = ["--clock", "realtime", *rerun]
    slave = start_side("slave", slave_cfg, out, ["--duration-s", str(SLAVE_S), *common])
    master = start_side("master", master_cfg, out, ["--duration-s", str(MASTER_S), *common])
    try:
        code, text = master.finish(90)
        assert code == 0, text
        code, text = slave.finish(90)
        assert code == 0, text
    finally:
        master.stop()
        slave.stop()
    s_file, m_file = read_rrd(tmp_path / "rrd/slave.rrd"), read_rrd(tmp_path / "rrd/master.rrd")
    # One recording: the same application and recording id (the session id) in both files.
    assert (s_file.application_id, s_file.recording_id) == ("telerehab", session)
    assert (m_file.application_id, m_file.recording_id) == ("telerehab", session)
    assert s_file.blueprints == m_file.blueprints == 1

    s_ticks, m_ticks = round(SLAVE_S * 1000), round(MASTER_S * 1000)
    npz_s, npz_m = slave.signals(), master.signals()
    assert npz_s["tick"].size == s_ticks and npz_m["tick"].size == m_ticks
    s, m = s_file.entities, m_file.entities
    # Every signal-table column, one row per tick of the whole trial, on the three timelines.
    for name in ("s_m", "sd_m_s", "force_n", "drawer_m", "error_m", "limits_active", "hold",
                 "patient_force_n"):
        entity = s[f"slave/signals/{name}"]
        assert entity.rows == s_ticks, name
        assert entity.timelines == TIMELINES, name
    for name in ("handle_m", "hand_force_n", "rendered_force_n", "feedback_force_n", "link_up"):
        assert m[f"master/signals/{name}"].rows == m_ticks, name
        assert m[f"master/signals/{name}"].timelines == TIMELINES, name
    force = s["slave/signals/force_n"]
    assert force.index["tick"] == list(range(s_ticks))
    np.testing.assert_array_equal(np.concatenate(force.components["Scalars:scalars"]),
                                  npz_s["force_n"])
    np.testing.assert_array_equal(
        np.concatenate(m["master/signals/rendered_force_n"].components["Scalars:scalars"]),
        npz_m["rendered_force_n"],
    )
    wall_ns = np.array(force.index["wall_time"])
    np.testing.assert_allclose(wall_ns * 1e-9, npz_s["wall_time_s"], rtol=0, atol=1e-6)
    # Real time: the lateness of every tick start, per process.
    assert s["slave/loop/lateness_ms"].rows == s_ticks
    assert m["master/loop/lateness_ms"].rows == m_ticks
    # Link statistics at ~5 Hz; the last sample is the end-of-run figure the process printed.
    accepted = m["master/link/accepted"]
    assert accepted.rows >= MASTER_S * 2 and accepted.timelines == TIMELINES
    final = np.concatenate(accepted.components["Scalars:scalars"])[-1]
    assert final == master.stats()["link"]["accepted"] > 0.5 * m_ticks
    for name in ("dropped", "rejected", "delay_p50_ms", "sent_lost"):
        assert f"slave/link/{name}" in s and f"master/link/{name}" in m
    # 3-D: static geometry once, body poses and the wrist force at ~30 Hz (fewer when busy).
    assert s["slave/world/link_s/capsule"].static_rows == 1
    frames = s["slave/world/link_s"].rows
    assert SLAVE_S * 10 <= frames <= SLAVE_S * 31
    for name in ("ee", "drawer_drawer", "drawer_handle", "wrist_force", "patient_spring"):
        assert s[f"slave/world/{name}"].rows == frames, name
        assert s[f"slave/world/{name}"].timelines == TIMELINES, name
    assert m["master/device/handle"].rows == len(range(0, m_ticks, 33))
    # The engage event of the slave.
    assert any("engaged" in t[0] for t in s["slave/events"].components["TextLog:text"])
