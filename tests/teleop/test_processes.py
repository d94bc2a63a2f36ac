"""Master and slave as real OS processes over real Zenoh sessions on loopback."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from telerehab.link.codec import decode_feedback
from telerehab.link.keys import feedback_key

from .procs import StreamWatch, free_port, session_name, start_side, write_configs

pytestmark = pytest.mark.integration

FULL_OPENING_M = 0.24


def _pair(tmp_path: Path, prefix: str) -> tuple[Path, Path, str]:
    port = free_port()
    session = session_name(prefix)
    endpoint = f"tcp/127.0.0.1:{port}"
    slave_cfg, master_cfg = write_configs(tmp_path, session, listen=endpoint, connect=endpoint)
    return slave_cfg, master_cfg, session


def test_realtime_tmkt_trial_over_zenoh_opens_the_drawer_and_saves_both_sides(
    tmp_path: Path,
) -> None:
    slave_cfg, master_cfg, _ = _pair(tmp_path, "rt")
    out = tmp_path / "run"
    slave = start_side("slave", slave_cfg, out, ["--duration-s", "14", "--clock", "realtime"])
    master = start_side("master", master_cfg, out, ["--duration-s", "10", "--clock", "realtime"])
    try:
        code, text = master.finish(60)
        assert code == 0, text
        code_s, text_s = slave.finish(60)
        assert code_s == 0, text_s
    finally:
        master.stop()
        slave.stop()
    s, m = slave.signals(), master.signals()
    engaged = s["hold"] == 0.0
    assert engaged.sum() > 9000  # about the master's 10 s
    assert s["drawer_m"].max() >= FULL_OPENING_M
    assert np.abs(s["force_n"]).max() < 60.0
    assert m["handle_m"].size == 10000
    assert np.isfinite(m["hand_force_n"]).all()
    stats_s, stats_m = slave.stats(), master.stats()
    assert stats_s["link"]["accepted"] > 9500
    assert stats_m["link"]["accepted"] > 9500
    assert sum(stats_s["link"]["rejected"].values()) == 0
    # One-way delay on loopback: the transport's tens of µs plus the wait for the slave's next
    # tick (0-1 ms, set by the two loops' relative phase), so under two ticks.
    assert stats_s["link"]["wall_delay_ms"]["p50_ms"] < 2.0
    assert "link received" in text and "one-way delay" in text_s


def test_lockstep_over_zenoh_equals_the_one_process_run(tmp_path: Path) -> None:
    from telerehab.config.master import load_master_config
    from telerehab.config.slave import load_slave_config
    from telerehab.session import run_pair
    from telerehab.teleoperator.build import build_operator

    slave_cfg, master_cfg, _ = _pair(tmp_path, "ls")
    args = ["--duration-s", "10", "--clock", "lockstep", "--seed", "7", "--delay-ms", "15",
            "--jitter-ms", "4", "--loss", "0.02"]
    out = tmp_path / "run"
    slave = start_side("slave", slave_cfg, out, args)
    master = start_side("master", master_cfg, out, args)
    try:
        code, text = master.finish(120)
        assert code == 0, text
        code_s, text_s = slave.finish(120)
        assert code_s == 0, text_s
    finally:
        master.stop()
        slave.stop()

    import dataclasses

    from telerehab.config.link import with_overrides

    def configure(cfg):  # type: ignore[no-untyped-def]
        link = with_overrides(cfg.link, delay_ms=15, jitter_ms=4, loss=0.02)
        clock = dataclasses.replace(cfg.clock, mode="lockstep")
        return dataclasses.replace(cfg, seed=7, link=link, clock=clock)

    mcfg = configure(load_master_config(master_cfg))
    scfg = configure(load_slave_config(slave_cfg))
    result = run_pair(mcfg, scfg, build_operator(mcfg), 10.0, "lockstep")
    two = slave.signals()
    one = result.slave.table
    assert two["s_m"].size == one.rows == 10000
    assert np.max(np.abs(two["s_m"] - one.column("s_m"))) <= 1e-9
    assert np.max(np.abs(two["force_n"] - one.column("force_n"))) <= 1e-9
    assert np.max(np.abs(master.signals()["handle_m"] - result.master.table.column("handle_m")))\
        <= 1e-9
    # Losses happened (2 %) and were the same ones.
    assert slave.stats()["link"]["dropped"] == result.slave.stats().dropped > 0
    assert two["drawer_m"].max() >= FULL_OPENING_M


def test_sigterm_stops_a_waiting_slave_cleanly_with_its_statistics(tmp_path: Path) -> None:
    slave_cfg, _, session = _pair(tmp_path, "term")
    endpoint = tomllib.loads(slave_cfg.read_text())["link"]["network"]["listen"][0]
    slave = start_side("slave", slave_cfg, tmp_path / "run", ["--clock", "realtime"])
    watch = StreamWatch(endpoint, feedback_key(session))
    try:
        watch.wait_for(decode_feedback, lambda m: m.sender_tick >= 100, 30.0)  # its loop runs
        watch.close()
        slave.stop()
        code, text = slave.finish(20)
    finally:
        watch.close()
        slave.stop()
    assert code == 0, text
    assert "ticks in" in text and "link received 0" in text
    stats = slave.stats()
    assert stats["stopped_early"] is True
    assert stats["ticks"] > 0
