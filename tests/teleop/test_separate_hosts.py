"""Master and slave on two "hosts": network namespaces joined by a veth pair, then a slow path."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest

from tests.harness.netns import (
    NetnsPair,
    harness_command,
    netns_pair_fixture,  # noqa: F401  (registers the netns_pair fixture)
    popen_in,
    read_ready_line,
    stop_process,
)

from .procs import Side, session_name, start_side, write_configs

pytestmark = pytest.mark.integration

SLAVE_PORT = 7447
RELAY_PORT = 7448


def _run(
    pair: NetnsPair, tmp_path: Path, name: str, connect: str, seconds: float, extra: list[str]
) -> tuple[Side, Side]:
    session = session_name(name)
    slave_cfg, master_cfg = write_configs(
        tmp_path / name,
        session,
        listen=f"tcp/{pair.ip_b}:{SLAVE_PORT}",
        connect=connect,
    )
    out = tmp_path / name / "run"
    slave = start_side(
        "slave", slave_cfg, out, ["--duration-s", str(seconds + 5)],
        prefix=["ip", "netns", "exec", pair.ns_b],
    )
    master = start_side(
        "master", master_cfg, out, ["--duration-s", str(seconds), *extra],
        prefix=["ip", "netns", "exec", pair.ns_a],
    )
    try:
        code, text = master.finish(90)
        assert code == 0, text
        code, text = slave.finish(90)
        assert code == 0, text
    finally:
        master.stop()
        slave.stop()
    return slave, master


def _p50_ms(side: Side) -> float:
    value: float = side.stats()["link"]["wall_delay_ms"]["p50_ms"]
    return value


def test_a_trial_across_two_network_namespaces_and_a_20_ms_path(
    netns_pair: NetnsPair, tmp_path: Path
) -> None:
    direct = f"tcp/{netns_pair.ip_b}:{SLAVE_PORT}"
    # 1. Two "hosts", a real network between them: the trial works.
    slave, master = _run(netns_pair, tmp_path, "direct", direct, 10.0, [])
    signals = slave.signals()
    assert signals["drawer_m"].max() >= 0.24
    assert np.abs(signals["force_n"]).max() < 60.0
    base_cmd_ms, base_fb_ms = _p50_ms(slave), _p50_ms(master)
    print(f"direct: drawer {signals['drawer_m'].max():.4f} m, one-way {base_cmd_ms:.3f} ms "
          f"(commands), {base_fb_ms:.3f} ms (feedback)")
    assert base_cmd_ms < 2.0 and base_fb_ms < 2.0

    # 2. The real path delayed by 20 ms each way (a relay in the master's namespace, since this
    # kernel has no netem), no injected delay: the link measures 20 ms.
    relay = popen_in(
        netns_pair.ns_a,
        harness_command(
            "relay",
            "--listen", f"{netns_pair.ip_a}:{RELAY_PORT}",
            "--target", f"{netns_pair.ip_b}:{SLAVE_PORT}",
            "--delay-ms-forward", "20",
            "--delay-ms-backward", "20",
        ),
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        read_ready_line(relay, "relay ready", 10.0)
        slave, master = _run(
            netns_pair, tmp_path, "relayed", f"tcp/{netns_pair.ip_a}:{RELAY_PORT}", 4.0, []
        )
    finally:
        stop_process(relay)
    relayed_cmd_ms, relayed_fb_ms = _p50_ms(slave), _p50_ms(master)
    print(f"relayed 20 ms: {relayed_cmd_ms:.3f} / {relayed_fb_ms:.3f} ms")
    assert relayed_cmd_ms - base_cmd_ms == pytest.approx(20.0, abs=3.0)
    assert relayed_fb_ms - base_fb_ms == pytest.approx(20.0, abs=3.0)

    # 3. The undelayed path with 20 ms injected by the link (commands only): the same figure.
    slave, master = _run(netns_pair, tmp_path, "injected", direct, 4.0, ["--delay-ms", "20"])
    injected_cmd_ms = _p50_ms(slave)
    print(f"injected 20 ms: {injected_cmd_ms:.3f} / {_p50_ms(master):.3f} ms")
    assert injected_cmd_ms - base_cmd_ms == pytest.approx(20.0, abs=3.0)
    assert injected_cmd_ms == pytest.approx(relayed_cmd_ms, abs=3.0)
    assert _p50_ms(master) - base_fb_ms == pytest.approx(0.0, abs=2.0)
