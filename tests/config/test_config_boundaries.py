"""Loading a config builds no robot; the TDE bound is checked where the robot is; moved keys."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from telerehab.cli import main
from telerehab.config.master import master_config_from_mapping
from telerehab.config.slave import SlaveConfig, load_slave_config, slave_config_from_mapping
from telerehab.errors import ConfigError
from telerehab.robot.bounds import tde_mbar_bound
from telerehab.robot.station import SlaveStation

ROOT = Path(__file__).resolve().parents[2]

_PROBE = """
import json, sys
from telerehab.config.master import load_master_config
from telerehab.config.slave import load_slave_config
load_slave_config(sys.argv[1]); load_master_config(sys.argv[2])
heavy = sorted(m for m in sys.modules
               if m.split(".")[0] in ("mujoco", "pinocchio") or m.startswith("telerehab.robot"))
print(json.dumps(heavy))
"""


def test_loading_the_configs_imports_no_robot_model() -> None:
    out = subprocess.run(
        [sys.executable, "-c", _PROBE, str(ROOT / "configs" / "slave.toml"),
         str(ROOT / "configs" / "master.toml")],
        capture_output=True, text=True, check=True, cwd=ROOT, timeout=120,
    )
    assert json.loads(out.stdout.strip().splitlines()[-1]) == []


def _too_big_mbar(tmp_path: Path) -> Path:
    bound = tde_mbar_bound(SlaveConfig())
    too_big = [0.5 * b for b in bound]
    too_big[6] = 1.01 * bound[6]
    path = tmp_path / "slave.toml"
    path.write_text(f"[controller.tde]\nmbar_kg_m2 = {too_big}\n")
    return path


BOUND_MESSAGE = r"controller\.tde\.mbar_kg_m2\[6\] = .*: must be > 0 and < .*larger diverges"


def test_config_check_reports_a_tde_gain_beyond_the_bound(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _too_big_mbar(tmp_path)
    assert main(["config", "check", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert re.search(f"{re.escape(str(path))}: {BOUND_MESSAGE}", err), err


def test_building_the_station_reports_a_tde_gain_beyond_the_bound(tmp_path: Path) -> None:
    cfg = load_slave_config(_too_big_mbar(tmp_path))
    with pytest.raises(ConfigError, match=f"^x.toml: {BOUND_MESSAGE}"):
        SlaveStation(cfg, source="x.toml")


def test_the_old_watchdog_key_says_where_it_went() -> None:
    with pytest.raises(ConfigError, match=r"^s.toml: link.watchdog_timeout_s = 0.05: moved; .*"
                       r"safety.watchdog_timeout_s"):
        slave_config_from_mapping({"link": {"watchdog_timeout_s": 0.05}}, "s.toml")
    with pytest.raises(ConfigError, match=r"^m.toml: link.watchdog_timeout_s = 0.05: moved; "
                       r".*feedback_timeout_s"):
        master_config_from_mapping({"link": {"watchdog_timeout_s": 0.05}}, "m.toml")


def test_the_watchdog_has_one_home_and_one_range() -> None:
    cfg = slave_config_from_mapping({"safety": {"watchdog_timeout_s": 0.2}}, "s.toml")
    assert cfg.safety.watchdog_timeout_s == 0.2
    assert not hasattr(cfg.link, "watchdog_timeout_s")
    with pytest.raises(ConfigError, match=r"^s.toml: safety.watchdog_timeout_s = 0.001: must be "
                       r">= 0.002 and <= 10.0"):
        slave_config_from_mapping({"safety": {"watchdog_timeout_s": 0.001}}, "s.toml")
