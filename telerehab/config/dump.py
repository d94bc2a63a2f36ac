"""A configuration written back: as TOML (for the processes an experiment starts) or as JSON.

The TOML output loads back (``load_slave_config`` / ``load_master_config``) into an equal config:
every field is written, sections as tables in field order, tuples as arrays, ``None`` left out
(the loaders' default for an optional value).
"""

from __future__ import annotations

import dataclasses
import json
import math
from typing import Any

from telerehab.errors import ConfigError

__all__ = ["config_json", "to_toml"]


def to_toml(cfg: Any) -> str:
    """The TOML text of a config dataclass (one of the project's, or a section of one).

    Raises:
        ConfigError: a field holds a value TOML cannot carry (a non-finite float).
    """
    if not dataclasses.is_dataclass(cfg) or isinstance(cfg, type):
        raise ConfigError(f"to_toml: {type(cfg).__name__} is not a config dataclass")
    lines: list[str] = []
    _table(cfg, (), lines)
    return "\n".join(lines) + "\n"


def _table(obj: Any, path: tuple[str, ...], lines: list[str]) -> None:
    scalars: list[str] = []
    sections: list[tuple[str, Any]] = []
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if value is None:
            continue
        if dataclasses.is_dataclass(value):
            sections.append((f.name, value))
        else:
            scalars.append(f"{f.name} = {_value(value, (*path, f.name))}")
    if path and (scalars or not sections):
        lines.append(f"[{'.'.join(path)}]")
    lines.extend(scalars)
    for name, value in sections:
        _table(value, (*path, name), lines)


def _value(value: Any, path: tuple[str, ...]) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ConfigError(f"{'.'.join(path)} = {value}: TOML needs a finite number here")
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)  # a TOML basic string is a JSON string for these characters
    if isinstance(value, tuple | list):
        return "[" + ", ".join(_value(v, path) for v in value) + "]"
    raise ConfigError(f"{'.'.join(path)}: a {type(value).__name__} cannot be written to TOML")


def config_json(value: Any) -> Any:
    """A config (or a part of one) as plain JSON values (an episode's metadata).

    Sections become objects, tuples lists, non-finite floats and anything else strings.
    """
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        value = dataclasses.asdict(value)
    if isinstance(value, dict):
        return {str(k): config_json(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [config_json(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, str | int | float | bool) or value is None:
        return value
    return str(value)
