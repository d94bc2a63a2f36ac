"""The process harness: configs through the dumper, clean stops, nothing outlives a pair."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import pytest

from telerehab.config.master import load_master_config
from telerehab.config.slave import load_slave_config
from telerehab.errors import ConfigError
from telerehab.harness import Child, Pair, SideTimeoutError, merged, write_pair_configs

_IGNORES_SIGTERM = (
    "import signal, sys, time\n"
    "signal.signal(signal.SIGTERM, signal.SIG_IGN)\n"
    "print('ready', flush=True)\n"
    "time.sleep(60)\n"
)


def test_pair_configs_load_back_with_the_extra_tables(tmp_path: Path) -> None:
    configs = write_pair_configs(
        tmp_path, "s1", listen=["tcp/127.0.0.1:7999"], connect=["tcp/127.0.0.1:7999"],
        slave={"seed": 3, "link": {"network": {"low_latency": True}}},
        master={"link": {"impairment": {"delay_steps_s": [[1.0, 0.1]]}}},
    )
    slave = load_slave_config(configs.slave_toml)
    master = load_master_config(configs.master_toml)
    assert slave.link.session_id == master.link.session_id == "s1"
    assert slave.seed == 3 and slave.link.network.low_latency
    assert slave.link.network.listen == master.link.network.connect == ("tcp/127.0.0.1:7999",)
    assert master.link.impairment.delay_steps_s == ((1.0, 0.1),)
    assert configs.toml("slave") == configs.slave_toml


def test_a_wrong_key_is_refused_before_any_process_starts(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="nonsense"):
        write_pair_configs(tmp_path, "s", listen=[], connect=[], slave={"nonsense": 1})


def test_merged_lays_tables_over_key_by_key() -> None:
    base = {"link": {"session_id": "a", "network": {"listen": ["x"]}}}
    out = merged(base, {"link": {"network": {"mode": "client"}}, "seed": 1})
    assert out == {"link": {"session_id": "a", "network": {"listen": ["x"], "mode": "client"}},
                   "seed": 1}
    assert base == {"link": {"session_id": "a", "network": {"listen": ["x"]}}}


def _ready(child: Child) -> None:
    deadline = time.monotonic() + 30.0
    while "ready" not in child.log_text():
        assert time.monotonic() < deadline and child.running(), child.log_text()
        time.sleep(0.01)


def test_a_child_that_ignores_sigterm_is_killed_and_named(tmp_path: Path) -> None:
    child = Child("stubborn", [sys.executable, "-c", _IGNORES_SIGTERM], tmp_path / "s.log")
    try:
        _ready(child)
        with pytest.raises(SideTimeoutError, match="stubborn did not finish within 0 s"):
            child.stop(term_wait_s=0.2)
        assert not child.running()
    finally:
        child.close()


def test_closing_a_pair_stops_every_child(tmp_path: Path) -> None:
    with Pair(tmp_path) as pair:
        children = [pair.start_child(f"c{k}", [sys.executable, "-c", _IGNORES_SIGTERM])
                    for k in range(2)]
        for child in children:
            _ready(child)
        pair.close(term_wait_s=0.2)
    assert all(not c.running() for c in children)
