"""A full TMKT session between two real processes over mutual TLS, from configs/secure/."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from telerehab.security.pki import init_pki
from tests.teleop.procs import free_port, start_side

pytestmark = pytest.mark.integration

REPO = Path(__file__).resolve().parents[2]
FULL_OPENING_M = 0.24
EXAMPLE_ENDPOINT = "127.0.0.1:7447"


def _secure_configs(folder: Path) -> tuple[Path, Path]:
    """configs/secure/*.toml on a free port, with `certs init`'s output beside them."""
    folder.mkdir()
    port = free_port()
    for name in ("slave.toml", "master.toml"):
        text = (REPO / "configs" / "secure" / name).read_text()
        assert EXAMPLE_ENDPOINT in text and "tls/" in text
        (folder / name).write_text(text.replace(EXAMPLE_ENDPOINT, f"127.0.0.1:{port}"))
    init_pki(folder / "certs", "telerehab")  # the example files' session and paths
    return folder / "slave.toml", folder / "master.toml"


@pytest.mark.parametrize("clock", ["realtime", "lockstep"])
def test_a_tmkt_session_over_mutual_tls_opens_the_drawer(tmp_path: Path, clock: str) -> None:
    slave_cfg, master_cfg = _secure_configs(tmp_path / "side")
    out = tmp_path / "run"
    slave_s = "14" if clock == "realtime" else "10"
    slave = start_side("slave", slave_cfg, out, ["--duration-s", slave_s, "--clock", clock])
    master = start_side("master", master_cfg, out, ["--duration-s", "10", "--clock", clock])
    try:
        code, text = master.finish(90)
        assert code == 0, text
        code_s, text_s = slave.finish(90)
        assert code_s == 0, text_s
    finally:
        master.stop()
        slave.stop()
    s = slave.signals()
    assert s["drawer_m"].max() >= FULL_OPENING_M
    assert np.abs(s["force_n"]).max() < 60.0
    assert (s["hold"] == 0.0).sum() > 9000
    for side in (slave, master):
        link = side.stats()["link"]
        assert link["accepted"] > 9500, (side.role, link)
        assert sum(link["rejected"].values()) == 0


def test_the_example_configs_check_against_certs_init_output(tmp_path: Path) -> None:
    from telerehab.cli import main

    shutil.copytree(REPO / "configs" / "secure", tmp_path / "secure")
    init_pki(tmp_path / "secure" / "certs", "telerehab")
    assert main(["config", "check", str(tmp_path / "secure" / "slave.toml")]) == 0
    assert main(["config", "check", str(tmp_path / "secure" / "master.toml")]) == 0
