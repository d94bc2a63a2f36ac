from pathlib import Path

import numpy as np
import pytest

from telerehab.config.master import (
    DeviceConfig,
    MasterConfig,
    ReflectionConfig,
    load_master_config,
)
from telerehab.errors import ConfigError

ROOT = Path(__file__).resolve().parents[2]


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "master.toml"
    p.write_text(text)
    return p


def test_shipped_master_config_lists_the_defaults() -> None:
    cfg = load_master_config(ROOT / "configs" / "master.toml")
    assert cfg == MasterConfig()
    assert cfg.operator == "therapist"
    assert cfg.device.workspace_m[1] - cfg.device.home_position_m >= 0.30


def test_empty_file_gives_the_defaults(tmp_path: Path) -> None:
    assert load_master_config(write(tmp_path, "")) == MasterConfig()


@pytest.mark.parametrize(
    ("text", "pieces"),
    [
        ("[device]\nmass_kg = 1\n", ["device.mass_kg", "unknown key", "moving_mass_kg"]),
        ("[device]\nmoving_mass_kg = 0\n", ["device.moving_mass_kg", "0", "> 0.0"]),
        ("[device]\nmax_force_n = 'strong'\n", ["device.max_force_n", "a number"]),
        ("[device]\nworkspace_m = [0.3, -0.1]\n", ["device.workspace_m", "(lower, upper)"]),
        ("[device]\nworkspace_m = [0.3]\n", ["device.workspace_m", "exactly 2"]),
        ("[device]\nhome_position_m = 0.5\n", ["device.home_position_m", "0.5", "workspace_m"]),
        ("[device]\nwall_stiffness_n_m = 400000.0\nmoving_mass_kg = 0.2\n",
         ["device.wall_stiffness_n_m", "400000.0", "<= m/dt²"]),
        ("[reflection]\nforce_scale = -1.0\n", ["reflection.force_scale", "-1.0", "> 0.0"]),
        ("[reflection]\nposition_scale = 50\n", ["reflection.position_scale", "50", "<= 10.0"]),
        ("[reflection]\nposition_scale = 0.5\n",
         ["device.workspace_m", "position_scale = 0.5", "full_opening_m = 0.25"]),
        ("operator = 'puppet'\n", ["operator", "'therapist'", "'replay'"]),
        ("operator = 'replay'\n", ["replay.path", "needs a recording"]),
        ("operator = 'replay'\n[replay]\npath = 'gone.npz'\n",
         ["replay.path", "'gone.npz'", "recording not found"]),
        ("[replay]\nkind = 'dance'\n", ["replay.kind", "'force'", "'motion'"]),
        ("timestep_s = 0.5\n", ["timestep_s", "0.5", "<= 0.005"]),
        ("seed = -1\n", ["seed", ">= 0"]),
        ("[therapist]\narm_stiffness_n_m = [600.0, 200.0]\n",
         ["therapist.arm_stiffness_n_m", "(600.0, 200.0)", "low <= high"]),
        ("[therapist]\nvisual_delay_s = [0.1, nan]\n", ["therapist.visual_delay_s", "[1]", "nan"]),
        ("[therapist]\nmax_force_n = [-5.0, 40.0]\n",
         ["therapist.max_force_n", "[0]", "-5.0", "> 0.0"]),
        ("[therapist.reference]\nfull_opening_m = 0.4\n",
         ["therapist.reference.full_opening_m", "0.4", "<= 0.25"]),
        ("[therapist.reference]\nduration_s = [1.0, 2.0]\n",
         ["therapist.reference.duration_s", "(1.0, 2.0)", "max_mean_speed_m_s"]),
        ("[therapist.reference]\nmax_via_points = 1.5\n",
         ["therapist.reference.max_via_points", "an integer"]),
        ("this = = not toml", ["not valid TOML"]),
    ],
)
def test_bad_configs_name_file_field_value_and_allowed(tmp_path: Path, text: str,
                                                       pieces: list[str]) -> None:
    path = write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        load_master_config(path)
    msg = str(info.value)
    assert str(path) in msg
    assert "\n" not in msg
    for piece in pieces:
        assert piece in msg, msg


def test_replay_path_is_resolved_from_the_config_folder(tmp_path: Path) -> None:
    np.savez(tmp_path / "demo.npz", t_s=np.array([0.0, 1.0]), force_n=np.array([0.0, 1.0]))
    cfg = load_master_config(write(tmp_path, "operator = 'replay'\n[replay]\npath = 'demo.npz'\n"))
    assert cfg.replay.path == str(tmp_path / "demo.npz")


def test_missing_file_is_named(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="nothere.toml: config file not found"):
        load_master_config(tmp_path / "nothere.toml")


def test_config_built_in_code_is_checked_too() -> None:
    with pytest.raises(ConfigError, match="force_scale"):
        ReflectionConfig(force_scale=0.0)
    with pytest.raises(ConfigError, match="home_position_m"):
        DeviceConfig(home_position_m=-0.5)
    with pytest.raises(ConfigError, match="replay.path"):
        MasterConfig(operator="replay")
