"""A config written as TOML loads back into the same config."""

import dataclasses
from pathlib import Path

import pytest

from telerehab.config.dump import to_toml
from telerehab.config.master import MasterConfig, load_master_config
from telerehab.config.slave import SlaveConfig, load_slave_config
from telerehab.errors import ConfigError


def test_defaults_round_trip(tmp_path: Path) -> None:
    for cfg, load in ((SlaveConfig(), load_slave_config), (MasterConfig(), load_master_config)):
        path = tmp_path / f"{type(cfg).__name__}.toml"
        path.write_text(to_toml(cfg))
        assert load(path) == cfg


def test_changed_values_round_trip(tmp_path: Path) -> None:
    slave = SlaveConfig()
    slave = dataclasses.replace(
        slave,
        seed=7,
        drawer=dataclasses.replace(slave.drawer, blocked_at_m=0.2),
        passivity=dataclasses.replace(slave.passivity, mode="tdpa"),
        link=dataclasses.replace(slave.link, session_id="sweep-d50ms_tdpa"),
    )
    master = dataclasses.replace(MasterConfig(), push_after_reference_n=5.0)
    for cfg, load in ((slave, load_slave_config), (master, load_master_config)):
        path = tmp_path / "c.toml"
        path.write_text(to_toml(cfg))
        back = load(path)
        assert back == cfg
        assert back != type(cfg)()


def test_a_value_toml_cannot_carry_is_refused() -> None:
    @dataclasses.dataclass
    class Section:
        x: float = float("nan")

    with pytest.raises(ConfigError, match="x = nan"):
        to_toml(Section())
    with pytest.raises(ConfigError, match="not a config dataclass"):
        to_toml({"x": 1})
