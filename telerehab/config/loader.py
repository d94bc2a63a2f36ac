"""Generic TOML → frozen-dataclass loader with validation errors that name file, field and value."""

from __future__ import annotations

import dataclasses
import tomllib
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar, get_args, get_origin, get_type_hints

from telerehab.errors import ConfigError
from telerehab.validation import check_fields, describe_bounds, has_bounds, shown

T = TypeVar("T")


class _Where:
    """Where a value came from, for error messages: the file and the dotted field path."""

    def __init__(self, source: str, path: str, bounds: Mapping[str, Any] | None = None) -> None:
        self.source = source
        self.path = path
        self.bounds: Mapping[str, Any] = bounds or {}
        """The :func:`~telerehab.validation.bounded` metadata of the field, for messages."""

    def child(self, name: str, bounds: Mapping[str, Any] | None = None) -> _Where:
        if name.startswith("["):  # an array element: field[0], not field.[0]
            return _Where(self.source, self.path + name, self.bounds)
        return _Where(self.source, f"{self.path}.{name}" if self.path else name, bounds)

    def fail(self, value: Any, allowed: str) -> ConfigError:
        return ConfigError(f"{self.source}: {self.path or '<root>'} = {shown(value)}: {allowed}")


def _convert(value: Any, hint: Any, where: _Where) -> Any:
    """A TOML value as the field's Python type: tables to dataclasses, arrays to tuples.

    Ints become floats where a float is declared. What the value must be (its type, range,
    choices) the dataclass's constructor checks, once (:func:`~telerehab.validation.check_fields`).
    """
    origin = get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        if value is None:
            return None
        for arg in get_args(hint):
            if arg is not type(None) and _fits(value, arg):
                return _convert(value, arg, where)
        return value
    if dataclasses.is_dataclass(hint) and isinstance(hint, type):
        if not isinstance(value, Mapping):
            raise where.fail(value, f"must be a table of {hint.__name__} fields")
        return _build(hint, value, where)
    if origin is tuple:
        targs: tuple[Any, ...] = get_args(hint)
        if not isinstance(value, list | tuple):
            raise where.fail(value, f"must be an array ({_tuple_desc(targs)})")
        if len(targs) == 2 and targs[1] is Ellipsis:
            return tuple(_convert(v, targs[0], where.child(f"[{i}]")) for i, v in enumerate(value))
        if len(value) != len(targs):
            raise where.fail(value, f"must have exactly {len(targs)} elements")
        pairs = enumerate(zip(value, targs, strict=True))
        return tuple(_convert(v, a, where.child(f"[{i}]")) for i, (v, a) in pairs)
    if hint is float and isinstance(value, int) and not isinstance(value, bool):
        try:
            return float(value)
        except OverflowError:
            bounds = where.bounds
            allowed = f"{describe_bounds(bounds)}, " if has_bounds(bounds) else ""
            raise where.fail(
                value, f"must be {allowed}a number a float can hold (|x| < 1.8e308)"
            ) from None
    return value


def _fits(value: Any, hint: Any) -> bool:
    """Whether a TOML value is of the kind a Union's arm converts (a table, an array, ...)."""
    if dataclasses.is_dataclass(hint) and isinstance(hint, type):
        return isinstance(value, Mapping)
    if get_origin(hint) is tuple:
        return isinstance(value, list | tuple)
    return True


def _tuple_desc(args: tuple[Any, ...]) -> str:
    if len(args) == 2 and args[1] is Ellipsis:
        return f"any number of {getattr(args[0], '__name__', args[0])}"
    return f"{len(args)} elements"


def _build(cls: type[T], data: Mapping[str, Any], where: _Where) -> T:
    hints = get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise where.child(unknown[0]).fail(
            data[unknown[0]], f"unknown key; valid keys here: {', '.join(sorted(fields))}"
        )
    kwargs = {}
    for name, value in data.items():
        kwargs[name] = _convert(value, hints[name], where.child(name, fields[name].metadata))
    try:
        obj = cls(**kwargs)
        if not hasattr(cls, "__post_init__"):  # a plain dataclass: checked here instead
            check_fields(obj)
    except ConfigError as exc:
        prefix = where.path + "." if where.path else ""
        raise ConfigError(f"{where.source}: {prefix}{exc}") from None
    return obj


def load_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file; a missing or malformed file is a ConfigError naming it."""
    p = Path(path)
    try:
        with p.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"{p}: config file not found") from None
    except IsADirectoryError:
        raise ConfigError(f"{p}: is a directory, expected a TOML file") from None
    except OSError as exc:
        raise ConfigError(f"{p}: cannot be read: {exc.strerror or exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML: {exc}") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{p}: not UTF-8 text: {exc}") from None
    except ValueError as exc:  # tomllib's own: an integer of more than 4300 digits
        raise ConfigError(f"{p}: not valid TOML: {exc}") from None


def from_mapping(
    cls: type[T], data: Mapping[str, Any], source: str, moved: Mapping[str, str] | None = None
) -> T:
    """Build a config dataclass from a parsed mapping, validating every field.

    Args:
        cls: the frozen config dataclass.
        data: the parsed TOML (or any mapping).
        source: where it came from (a file name), used in error messages.
        moved: dotted keys of earlier versions of the file → what replaced them (a sentence
            naming the new key); such a key is refused with that sentence.

    Raises:
        ConfigError: naming the source, the dotted field, the value and what is allowed.
    """
    for old, new in (moved or {}).items():
        *sections, key = old.split(".")
        table: Any = data
        for section in sections:
            table = table.get(section) if isinstance(table, Mapping) else None
        if isinstance(table, Mapping) and key in table:
            raise ConfigError(f"{source}: {old} = {shown(table[key])}: moved; {new}")
    return _build(cls, data, _Where(source, ""))
