"""Typed, validated configuration loaded from TOML files in one place."""

from telerehab.config.loader import from_mapping, load_toml
from telerehab.config.slave import SlaveConfig, load_slave_config, slave_config_from_mapping

__all__ = [
    "SlaveConfig",
    "from_mapping",
    "load_slave_config",
    "load_toml",
    "slave_config_from_mapping",
]
