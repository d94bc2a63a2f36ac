"""The link's delays, the slave's watchdog and malformed floods, with real processes over Zenoh."""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np
import pytest

from telerehab.config.link import with_overrides
from telerehab.config.master import MasterConfig
from telerehab.config.slave import SlaveConfig
from telerehab.link.codec import decode_command, decode_feedback
from telerehab.link.keys import command_key, feedback_key
from telerehab.link.messages import FeedbackFlags, RejectReason
from telerehab.link.zenoh_transport import ZenohConfig, ZenohTransport
from telerehab.session import run_pair
from telerehab.teleoperator.build import build_operator
from tests.link.malformed import expected_counts, generate_malformed

from .procs import StreamWatch, free_port, session_name, start_side, write_configs

pytestmark = pytest.mark.integration

DT_S = 0.001
SAFE_HOLD = int(FeedbackFlags.SAFE_HOLD)


def _configs(tmp_path: Path, prefix: str) -> tuple[Path, Path, str, str]:
    port = free_port()
    session = session_name(prefix)
    endpoint = f"tcp/127.0.0.1:{port}"
    slave_cfg, master_cfg = write_configs(tmp_path, session, listen=endpoint, connect=endpoint)
    return slave_cfg, master_cfg, session, endpoint


def _run_pair_of_processes(
    tmp_path: Path, name: str, master_args: list[str], seconds: float
) -> dict[str, object]:
    slave_cfg, master_cfg, _, _ = _configs(tmp_path / name, name)
    out = tmp_path / name / "run"
    slave = start_side("slave", slave_cfg, out, ["--duration-s", str(seconds + 4)])
    master = start_side("master", master_cfg, out, ["--duration-s", str(seconds), *master_args])
    try:
        code, text = master.finish(60)
        assert code == 0, text
        code, text = slave.finish(60)
        assert code == 0, text
    finally:
        master.stop()
        slave.stop()
    return slave.stats()


def test_realtime_injected_delay_adds_exactly_its_value_to_the_measured_one_way_delay(
    tmp_path: Path,
) -> None:
    base = _run_pair_of_processes(tmp_path, "base", [], 3.0)
    delayed = _run_pair_of_processes(tmp_path, "d50", ["--delay-ms", "50"], 3.0)
    base_ms = base["link"]["wall_delay_ms"]["p50_ms"]  # type: ignore[index]
    delayed_ms = delayed["link"]["wall_delay_ms"]["p50_ms"]  # type: ignore[index]
    assert delayed_ms - base_ms == pytest.approx(50.0, abs=1.0)
    assert delayed["link"]["accepted"] > 2500  # type: ignore[index]


def test_lockstep_delay_is_exactly_d_ticks_in_both_directions() -> None:
    def delayed(cfg):  # type: ignore[no-untyped-def]
        link = with_overrides(cfg.link, delay_ms=20.0)
        return dataclasses.replace(cfg, link=link)

    mcfg, scfg = delayed(MasterConfig()), delayed(SlaveConfig())
    result = run_pair(mcfg, scfg, build_operator(mcfg), 1.0, "lockstep")
    for stats in (result.slave.stats(), result.master.stats()):
        assert stats.accepted == 1000 - 20
        assert stats.tick_delay.mean_ms == pytest.approx(20.0, abs=1e-9)
        assert stats.tick_delay.max_ms == pytest.approx(20.0, abs=1e-9)
        assert stats.tick_delay.p50_ms == pytest.approx(20.0, abs=1e-9)
    # Without injection it is the one tick of any sampled loop.
    result = run_pair(MasterConfig(), SlaveConfig(), build_operator(MasterConfig()), 0.5,
                      "lockstep")
    assert result.slave.stats().tick_delay.max_ms == pytest.approx(1.0, abs=1e-9)
    assert result.slave.stats().tick_delay.mean_ms == pytest.approx(1.0, abs=1e-9)


def test_killing_the_master_holds_the_slave_and_a_new_master_resumes(tmp_path: Path) -> None:
    slave_cfg, master_cfg, session, endpoint = _configs(tmp_path, "kill")
    out = tmp_path / "run"
    slave = start_side("slave", slave_cfg, out, ["--duration-s", "18"])
    watch = StreamWatch(endpoint, feedback_key(session))
    first = start_side("master", master_cfg, tmp_path / "m1", ["--duration-s", "60"])
    second = None
    try:
        # The first therapist is opening the drawer: kill their master mid-motion.
        watch.wait_for(decode_feedback, lambda m: m.drawer_position_m > 0.08, 40.0)
        first.proc.kill()
        first.proc.wait(10)
        # The slave is alone: wait for its hold, then 1.5 s more of its time.
        held = watch.wait_for(decode_feedback, lambda m: bool(m.flags & SAFE_HOLD), 10.0)
        watch.wait_for(
            decode_feedback, lambda m: m.sender_time_s >= held.sender_time_s + 1.5, 10.0
        )
        watch.close()
        second = start_side("master", master_cfg, tmp_path / "m2", ["--duration-s", "8"])
        code, text = second.finish(60)
        assert code == 0, text
        code, text = slave.finish(60)
        assert code == 0, text
    finally:
        watch.close()
        first.stop()
        if second is not None:
            second.stop()
        slave.stop()
    s = slave.signals()
    accepted = s["accepted"]
    hold = s["hold"]
    t = s["time_s"]
    # The first master's last command: where the accepted count stops rising for a long while.
    rises = np.flatnonzero(np.diff(accepted) > 0)
    gaps = np.diff(rises)
    i_gap = int(np.argmax(gaps))
    assert gaps[i_gap] > 1000  # more than a second without commands
    last_cmd = rises[i_gap] + 1
    resumed = rises[i_gap + 1] + 1
    assert hold[last_cmd] == 0.0  # it was engaged when the master died
    moving = np.abs(s["sd_m_s"][last_cmd - 200 : last_cmd]).max()
    assert moving > 0.005  # and moving: the hold has something to stop
    hold_start = last_cmd + int(np.argmax(hold[last_cmd:] == 1.0))
    assert (t[hold_start] - t[last_cmd]) <= 0.05 + 2 * DT_S
    settle = last_cmd + int(0.2 / DT_S)
    alone = slice(settle, resumed)
    assert np.abs(s["sd_m_s"][alone]).max() < 0.001
    assert hold[settle:resumed].min() == 1.0
    assert np.abs(s["force_n"]).max() < 60.0
    # The second master takes over within the watchdog silence and the trial goes on.
    re_engage = resumed + int(np.argmax(hold[resumed:] == 0.0))
    assert (t[re_engage] - t[resumed]) < 0.1
    drawer_at_resume = s["drawer_m"][re_engage]
    step = np.abs(np.diff(s["s_ref_m"][re_engage - 5 : re_engage + 50])).max()
    assert step < 0.3 * DT_S * 1.01  # no jump: at most the speed limit per tick
    assert s["drawer_m"][re_engage:].max() >= 0.24
    assert drawer_at_resume < 0.24
    stats = slave.stats()
    assert stats["link"]["stream_restarts"] == 1
    assert stats["holds"] >= 1


def test_a_flood_of_malformed_commands_is_rejected_and_counted_while_a_master_runs(
    tmp_path: Path,
) -> None:
    session = session_name("flood")
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    # The attacker is a peer on the path: it listens, and the master connects to it too (so it
    # sees the live commands, like an eavesdropper would), and it connects to the slave.
    spy_endpoint = f"tcp/127.0.0.1:{free_port()}"
    slave_cfg, master_cfg = write_configs(
        tmp_path, session, listen=endpoint, connect=endpoint,
        master={"link": {"network": {"connect": [endpoint, spy_endpoint]}}},
    )
    attacker = ZenohTransport(
        ZenohConfig(
            mode="peer",
            listen_endpoints=(spy_endpoint,),
            connect_endpoints=(endpoint,),
            subscriber_channel="fifo",
        )
    )
    out = tmp_path / "run"
    slave = start_side("slave", slave_cfg, out, ["--duration-s", "12"])
    master = start_side("master", master_cfg, tmp_path / "m", ["--duration-s", "9"])
    try:
        key = command_key(session)
        spy = attacker.subscribe(key)
        attacker.advertise(key, "block")
        # Past the master's start-up: a live command from its second half-second.
        observed = None
        deadline = time.monotonic() + 30.0
        while observed is None or observed.seq < 500:
            assert time.monotonic() < deadline, "no live command seen"
            observed = decode_command(spy.wait(deadline - time.monotonic())[-1])
        spy.close()  # its own FIFO would fill with the flood and block the publisher
        template = observed._replace(seq=max(observed.seq - 1000, 0))
        messages = generate_malformed(
            10_000, np.random.default_rng(5), session_id=session, template=template
        )
        start = time.monotonic()
        for i, message in enumerate(messages):
            attacker.publish(key, message.payload)
            if i % 20 == 19:
                # 20 per millisecond: the slave decodes them within its ticks.
                while time.monotonic() < start + (i + 1) / 20_000:
                    time.sleep(0.0002)
        code, text = master.finish(60)
        assert code == 0, text
        code, text = slave.finish(60)
        assert code == 0, text
    finally:
        attacker.close()
        master.stop()
        slave.stop()
    stats = slave.stats()["link"]
    expected = expected_counts(messages)
    assert sum(expected.values()) == 10_000
    assert {RejectReason(k): v for k, v in stats["rejected"].items()} == expected
    assert stats["received"] == stats["accepted"] + 10_000
    sent_by_master = master.stats()["ticks"]
    assert 0.9 * sent_by_master <= stats["accepted"] <= sent_by_master
    assert stats["stream_restarts"] == 0
    signals = slave.signals()
    assert signals["drawer_m"].max() >= 0.24
    assert np.abs(signals["force_n"]).max() < 60.0
