from pathlib import Path

import pytest

from telerehab.config.slave import SlaveConfig, load_slave_config
from telerehab.errors import ConfigError
from telerehab.robot.bounds import tde_mbar_bound

ROOT = Path(__file__).resolve().parents[2]


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "slave.toml"
    p.write_text(text)
    return p


def test_shipped_slave_config_loads() -> None:
    cfg = load_slave_config(ROOT / "configs" / "slave.toml")
    assert cfg.controller.mode == "tmkt"


@pytest.mark.parametrize(
    ("text", "pieces"),
    [
        ("[controller]\nmood = 1\n", ["controller.mood", "unknown key", "valid keys here"]),
        ("[drawer]\ncoulomb_friction_n = 'a lot'\n", ["drawer.coulomb_friction_n", "a number"]),
        ("[controller.impedance]\ndamping_n_s_m = -5.0\n",
         ["controller.impedance.damping_n_s_m", "-5.0", ">= 0.0"]),
        ("[controller]\nmode = 'remote'\n", ["controller.mode", "'tmkt'", "'rmkt_impedance'"]),
        ("[sim]\ndrawer_attached = 1\n", ["sim.drawer_attached", "true or false"]),
        ("[safety]\nworkspace_min_m = [0, 0]\n", ["safety.workspace_min_m", "exactly 3"]),
        ("[safety]\nworkspace_min_m = [1.0, 0, 0]\nworkspace_max_m = [0.5, 1, 1]\n",
         ["workspace_min_m[0]", "below"]),
        ("[controller.tde]\nmbar_kg_m2 = [1, 1, 1]\n", ["mbar_kg_m2", "7 values"]),
        ("this is = = not toml", ["not valid TOML"]),
        ("seed = -3\n", ["seed", ">= 0"]),
        ("[sim]\ntimestep_s = nan\n", ["sim.timestep_s", "nan"]),
    ],
)
def test_bad_configs_name_file_field_value_and_allowed(tmp_path: Path, text: str,
                                                       pieces: list[str]) -> None:
    path = write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        load_slave_config(path)
    msg = str(info.value)
    assert str(path) in msg
    assert "\n" not in msg
    for piece in pieces:
        assert piece in msg


def test_tde_gain_beyond_the_stability_bound_is_not_checked_on_load(tmp_path: Path) -> None:
    """Loading needs no robot model: the bound is checked where the station is built."""
    bound = tde_mbar_bound(SlaveConfig())
    too_big = list(0.5 * b for b in bound)
    too_big[6] = 1.01 * bound[6]
    path = write(tmp_path, f"[controller.tde]\nmbar_kg_m2 = {too_big}\n")
    assert load_slave_config(path).controller.tde.mbar_kg_m2[6] == pytest.approx(too_big[6])

def test_missing_file_is_named(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="nothere.toml: config file not found"):
        load_slave_config(tmp_path / "nothere.toml")


def test_config_built_in_code_is_checked_too() -> None:
    from telerehab.config.slave import ImpedanceConfig

    with pytest.raises(ConfigError, match="stiffness_n_m"):
        ImpedanceConfig(stiffness_n_m=-1.0)
