"""Regressions found by fuzzing (tools/fuzz.py): numbers no float holds, integers too long."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pytest

from telerehab.config.loader import from_mapping, load_toml
from telerehab.config.master import master_config_from_mapping
from telerehab.config.slave import SimConfig, load_slave_config, slave_config_from_mapping
from telerehab.errors import ConfigError


@dataclass(frozen=True)
class _Unbounded:
    x_m: float = 0.0
    n: int = 0


@pytest.mark.parametrize("digits", [400, -400, 5000])
def test_an_integer_beyond_float_range_is_a_config_error(digits: int) -> None:
    value = 10 ** abs(digits) * (1 if digits > 0 else -1)
    with pytest.raises(ConfigError, match=r"^x.toml: sim.timestep_s = .*: must be >= 0.0001"):
        slave_config_from_mapping({"sim": {"timestep_s": value}}, "x.toml")
    with pytest.raises(ConfigError, match=r"^x.toml: timestep_s = "):
        master_config_from_mapping({"timestep_s": value}, "x.toml")


def test_an_unbounded_float_field_refuses_what_no_float_holds() -> None:
    with pytest.raises(ConfigError, match=r"^x.toml: x_m = .*a float can hold"):
        from_mapping(_Unbounded, {"x_m": 10**400}, "x.toml")
    assert from_mapping(_Unbounded, {"n": 10**400}, "x.toml").n == 10**400  # an int is an int


def test_a_value_in_an_error_is_cut_to_a_readable_length() -> None:
    with pytest.raises(ConfigError) as err:
        slave_config_from_mapping({"sim": {"timestep_s": 10**5000}}, "x.toml")
    assert len(str(err.value)) < 300
    assert "<an integer of 16610 bits>" in str(err.value)


def test_a_config_built_in_code_with_a_huge_number_is_refused() -> None:
    with pytest.raises(ConfigError, match="timestep_s = .*: must be"):
        SimConfig(timestep_s=10**400)  # type: ignore[arg-type]


def test_a_toml_integer_of_more_than_4300_digits_is_a_config_error(tmp_path: Path) -> None:
    path = tmp_path / "slave.toml"
    path.write_text("seed = " + "9" * 5000 + "\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_toml(path)
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_slave_config(path)
