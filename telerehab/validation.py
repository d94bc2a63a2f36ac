"""The one set of validators of every settings dataclass: typed fields, numeric bounds.

A settings class is a frozen dataclass whose numeric fields are declared with :func:`bounded`
and whose ``__post_init__`` calls :func:`check_fields`: its constructor is the boundary every
value passes, whether it comes from a TOML file (:mod:`telerehab.config.loader` converts the
types and prefixes the file and the section), from the command line or from code. A check
failing raises :class:`~telerehab.errors.ConfigError` as ``<field> = <value>: <what is
allowed>``. Function arguments that are not settings are checked by :func:`check_number` and
:func:`check_choice`, which word their errors the same way.

This module imports nothing of the package but its errors, so every layer may use it.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from collections.abc import Collection, Mapping
from typing import Any, Literal, get_args, get_origin, get_type_hints

from telerehab.errors import ConfigError

__all__ = [
    "bounded",
    "check_choice",
    "check_fields",
    "check_number",
    "describe_bounds",
    "has_bounds",
    "shown",
    "within_bounds",
]


def bounded(
    default: Any,
    *,
    ge: float | None = None,
    gt: float | None = None,
    le: float | None = None,
    lt: float | None = None,
    doc: str = "",
) -> Any:
    """A dataclass field with numeric bounds, checked by :func:`check_fields`.

    On a tuple field the bounds apply to every element.

    Args:
        default: default value (a tuple default is stored as is; tuples are immutable);
            ``dataclasses.MISSING`` for a field without one.
        ge: inclusive lower bound.
        gt: exclusive lower bound.
        le: inclusive upper bound.
        lt: exclusive upper bound.
        doc: one-line description with units.
    """
    meta = {"ge": ge, "gt": gt, "le": le, "lt": lt, "doc": doc}
    return dataclasses.field(default=default, metadata=meta)


def describe_bounds(meta: Mapping[str, Any]) -> str:
    """The bounds of a :func:`bounded` field in words, e.g. ``> 0.0 and <= 10.0``."""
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


def has_bounds(meta: Mapping[str, Any]) -> bool:
    """Whether a field's metadata names at least one bound."""
    return any(meta.get(k) is not None for k in ("ge", "gt", "le", "lt"))


def within_bounds(value: int | float, meta: Mapping[str, Any]) -> bool:
    """Whether a number is finite and within a field's bounds (an int is compared exactly)."""
    # float(value) overflows beyond 1.8e308 (TOML ints are unbounded): compare the int itself.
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


_SHOWN_MAX_CHARS = 200
"""Longest value quoted in an error message [characters]."""


def shown(value: Any) -> str:
    """``repr(value)`` for an error message: cut if long, never raising."""
    try:
        text = repr(value)
    except ValueError:  # an int beyond sys.get_int_max_str_digits() digits
        return f"<an integer of {value.bit_length()} bits>" if isinstance(value, int) else "<?>"
    return text if len(text) <= _SHOWN_MAX_CHARS else text[:_SHOWN_MAX_CHARS] + "…"


_HINTS: dict[type, dict[str, Any]] = {}
"""Resolved field types per settings class (resolving them costs more than checking)."""


def _hints(cls: type) -> dict[str, Any]:
    hints = _HINTS.get(cls)
    if hints is None:
        hints = _HINTS[cls] = get_type_hints(cls)
    return hints


def _problem(value: Any, hint: Any, meta: Mapping[str, Any]) -> tuple[str, Any, str] | None:
    """What is wrong with one value of a field: (index suffix, offending value, allowed)."""
    origin = get_origin(hint)
    if hint is Any:
        return None
    if origin is Literal:
        choices = get_args(hint)
        if not isinstance(value, str | int) or value not in choices:
            return "", value, f"must be one of {', '.join(repr(c) for c in choices)}"
        return None
    if origin in (typing.Union, types.UnionType):
        args = get_args(hint)
        if value is None and type(None) in args:
            return None
        problems = [_problem(value, a, meta) for a in args if a is not type(None)]
        if any(p is None for p in problems):
            return None
        return problems[-1] if problems else ("", value, f"must be a {hint}")
    if dataclasses.is_dataclass(hint) and isinstance(hint, type):
        if not isinstance(value, hint):
            return "", value, f"must be a {hint.__name__}"
        return None  # its own constructor checked it
    if origin is tuple:
        targs: tuple[Any, ...] = get_args(hint)
        if not isinstance(value, tuple):
            return "", value, "must be a tuple"
        if len(targs) == 2 and targs[1] is Ellipsis:
            elements = [(v, targs[0]) for v in value]
        elif len(value) != len(targs):
            return "", value, f"must have exactly {len(targs)} elements"
        else:
            elements = list(zip(value, targs, strict=True))
        for i, (v, arg) in enumerate(elements):
            problem = _problem(v, arg, meta)
            if problem is not None:
                return f"[{i}]{problem[0]}", problem[1], problem[2]
        return None
    if hint is bool:
        return None if isinstance(value, bool) else ("", value, "must be true or false")
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            return "", value, "must be an integer"
        if not within_bounds(value, meta):
            return "", value, f"must be {describe_bounds(meta)}"
        return None
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            return "", value, "must be a number"
        if not within_bounds(value, meta):
            return "", value, f"must be {describe_bounds(meta)}"
        return None
    if hint is str:
        return None if isinstance(value, str) else ("", value, "must be a string")
    if isinstance(hint, type):
        return None if isinstance(value, hint) else ("", value, f"must be a {hint.__name__}")
    return None  # a type this checker does not know (a Protocol, a TypeVar): the class checks


def check_fields(obj: Any) -> None:
    """Check every field of a settings dataclass against its type and its :func:`bounded` bounds.

    Literal fields must hold one of their values, numbers must be finite and within bounds
    (every element of a tuple), bools, ints and strings must be of that type; a nested settings
    dataclass is trusted, its own constructor checked it. Call it first in ``__post_init__``,
    then check what relates fields to each other.

    Raises:
        ConfigError: ``<field>[<index>] = <value>: <what is allowed>``.
    """
    hints = _hints(type(obj))
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        problem = _problem(value, hints[f.name], f.metadata)
        if problem is not None:
            suffix, bad, allowed = problem
            raise ConfigError(f"{f.name}{suffix} = {shown(bad)}: {allowed}")


def check_number(
    name: str,
    value: object,
    *,
    ge: float | None = None,
    gt: float | None = None,
    le: float | None = None,
    lt: float | None = None,
    integer: bool = False,
) -> None:
    """Check a function argument that is a number (an int if ``integer``) within bounds.

    Args:
        name: what the value is, for the message (``Owner.argument``).
        value: the value.
        ge: inclusive lower bound.
        gt: exclusive lower bound.
        le: inclusive upper bound.
        lt: exclusive upper bound.
        integer: the value must be an int (not a bool).

    Raises:
        ConfigError: ``<name> = <value>: <what is allowed>``.
    """
    meta = {"ge": ge, "gt": gt, "le": le, "lt": lt}
    kind = "an integer" if integer else "a number"
    ok_type = (type(value) is int) if integer else (
        not isinstance(value, bool) and isinstance(value, int | float)
    )
    if not ok_type or not within_bounds(value, meta):  # type: ignore[arg-type]
        raise ConfigError(f"{name} = {shown(value)}: must be {kind}, {describe_bounds(meta)}")


def check_choice(name: str, value: object, choices: Collection[str]) -> None:
    """Check a function argument that is one of a closed set of strings.

    Raises:
        ConfigError: ``<name> = <value>: must be one of <choices>``.
    """
    if type(value) is not str or value not in choices:
        allowed = ", ".join(repr(c) for c in choices)
        raise ConfigError(f"{name} = {shown(value)}: must be one of {allowed}")
