"""Generic TOML → frozen-dataclass loader with validation errors that name file, field and value."""

from __future__ import annotations

import dataclasses
import math
import tomllib
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal, TypeVar, get_args, get_origin, get_type_hints

from telerehab.errors import ConfigError

T = TypeVar("T")


def bounded(
    default: Any,
    *,
    ge: float | None = None,
    gt: float | None = None,
    le: float | None = None,
    lt: float | None = None,
    doc: str = "",
) -> Any:
    """A dataclass field with numeric bounds checked by the loader and by `check_bounds`.

    Args:
        default: default value (a tuple default is stored as is; tuples are immutable).
        ge: inclusive lower bound.
        gt: exclusive lower bound.
        le: inclusive upper bound.
        lt: exclusive upper bound.
        doc: one-line description with units, shown in errors.
    """
    meta = {"ge": ge, "gt": gt, "le": le, "lt": lt, "doc": doc}
    return dataclasses.field(default=default, metadata=meta)


def _describe_bounds(meta: Mapping[str, Any]) -> str:
    parts = []
    if meta.get("gt") is not None:
        parts.append(f"> {meta['gt']}")
    if meta.get("ge") is not None:
        parts.append(f">= {meta['ge']}")
    if meta.get("lt") is not None:
        parts.append(f"< {meta['lt']}")
    if meta.get("le") is not None:
        parts.append(f"<= {meta['le']}")
    return " and ".join(parts) if parts else "any finite number"


def _check_number(value: int | float, meta: Mapping[str, Any]) -> bool:
    # An int is compared exactly: float(value) overflows beyond 1.8e308 (TOML ints are unbounded).
    if isinstance(value, float) and not math.isfinite(value):
        return False
    if meta.get("gt") is not None and not value > meta["gt"]:
        return False
    if meta.get("ge") is not None and not value >= meta["ge"]:
        return False
    if meta.get("lt") is not None and not value < meta["lt"]:
        return False
    if meta.get("le") is not None and not value <= meta["le"]:
        return False
    return True


class _Where:
    """Where a value came from, for error messages: the file and the dotted field path."""

    def __init__(self, source: str, path: str) -> None:
        self.source = source
        self.path = path

    def child(self, name: str) -> _Where:
        if name.startswith("["):  # an array element: field[0], not field.[0]
            return _Where(self.source, self.path + name)
        return _Where(self.source, f"{self.path}.{name}" if self.path else name)

    def fail(self, value: Any, allowed: str) -> ConfigError:
        return ConfigError(f"{self.source}: {self.path or '<root>'} = {_shown(value)}: {allowed}")


_SHOWN_MAX_CHARS = 200
"""Longest value quoted in an error message [characters]."""


def _shown(value: Any) -> str:
    """``repr(value)`` for an error message: cut if long, never raising."""
    try:
        text = repr(value)
    except ValueError:  # an int beyond sys.get_int_max_str_digits() digits
        return f"<an integer of {value.bit_length()} bits>" if isinstance(value, int) else "<?>"
    return text if len(text) <= _SHOWN_MAX_CHARS else text[:_SHOWN_MAX_CHARS] + "…"


def _convert(value: Any, hint: Any, where: _Where, meta: Mapping[str, Any]) -> Any:
    origin = get_origin(hint)
    if hint is Any:
        return value
    if origin is Literal:
        choices = get_args(hint)
        if value not in choices:
            raise where.fail(value, f"must be one of {', '.join(repr(c) for c in choices)}")
        return value
    if origin in (typing.Union, types.UnionType):
        args = [a for a in get_args(hint) if a is not type(None)]
        if value is None and len(args) < len(get_args(hint)):
            return None
        errors = []
        for arg in args:
            try:
                return _convert(value, arg, where, meta)
            except ConfigError as exc:
                errors.append(str(exc))
        if errors:
            raise ConfigError(errors[-1])
        raise where.fail(value, f"has the wrong type {hint}")
    if dataclasses.is_dataclass(hint) and isinstance(hint, type):
        if not isinstance(value, Mapping):
            raise where.fail(value, f"must be a table of {hint.__name__} fields")
        return _build(hint, value, where)
    if origin is tuple:
        targs: tuple[Any, ...] = get_args(hint)
        if not isinstance(value, list | tuple):
            raise where.fail(value, f"must be an array ({_tuple_desc(targs)})")
        if len(targs) == 2 and targs[1] is Ellipsis:
            return tuple(
                _convert(v, targs[0], where.child(f"[{i}]"), meta) for i, v in enumerate(value)
            )
        if len(value) != len(targs):
            raise where.fail(value, f"must have exactly {len(targs)} elements")
        pairs = enumerate(zip(value, targs, strict=True))
        return tuple(_convert(v, a, where.child(f"[{i}]"), meta) for i, (v, a) in pairs)
    if hint is bool:
        if not isinstance(value, bool):
            raise where.fail(value, "must be true or false")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise where.fail(value, "must be an integer")
        if not _check_number(value, meta):
            raise where.fail(value, f"must be {_describe_bounds(meta)}")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise where.fail(value, "must be a number")
        if not _check_number(value, meta):
            raise where.fail(value, f"must be {_describe_bounds(meta)}")
        try:
            return float(value)
        except OverflowError:
            raise where.fail(value, "must be a number a float can hold (|x| < 1.8e308)") from None
    if hint is str:
        if not isinstance(value, str):
            raise where.fail(value, "must be a string")
        return value
    raise where.fail(value, f"has an unsupported type {hint!r}")  # pragma: no cover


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
        kwargs[name] = _convert(value, hints[name], where.child(name), fields[name].metadata)
    try:
        return cls(**kwargs)
    except ConfigError as exc:
        prefix = where.path + "." if where.path else ""
        raise ConfigError(f"{where.source}: {prefix}{exc}") from None


def check_bounds(obj: Any) -> None:
    """Check every `bounded` field of a (nested) config dataclass; raise ConfigError if one fails.

    Used from ``__post_init__`` so that configs built in code are checked like loaded ones.
    """
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        values = value if isinstance(value, tuple) else (value,)
        for v in values:
            if isinstance(v, int | float) and not isinstance(v, bool) and f.metadata:
                if not _check_number(v, f.metadata):
                    raise ConfigError(
                        f"{f.name} = {_shown(value)}: must be {_describe_bounds(f.metadata)}"
                    )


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


def from_mapping(cls: type[T], data: Mapping[str, Any], source: str) -> T:
    """Build a config dataclass from a parsed mapping, validating every field.

    Args:
        cls: the frozen config dataclass.
        data: the parsed TOML (or any mapping).
        source: where it came from (a file name), used in error messages.

    Raises:
        ConfigError: naming the source, the dotted field, the value and what is allowed.
    """
    return _build(cls, data, _Where(source, ""))
