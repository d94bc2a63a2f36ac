"""Field checks shared by the link's config dataclasses; each raises ConfigError with evidence."""

import math
from collections.abc import Collection

from telerehab.errors import ConfigError


def check_real(
    owner: str,
    field: str,
    value: object,
    low: float,
    high: float,
    *,
    low_open: bool = False,
) -> float:
    """Check that a config field is a finite real number in a range.

    Args:
        owner: name of the config class, for the message.
        field: name of the field.
        value: the value to check.
        low: smallest allowed value.
        high: largest allowed value.
        low_open: if True, ``low`` itself is not allowed.

    Returns:
        The value as a float.

    Raises:
        ConfigError: naming the field, the value and the allowed range.
    """
    bracket = "(" if low_open else "["
    allowed = f"a finite number in {bracket}{low}, {high}]"
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{owner}.{field}={value!r} is not a number; allowed: {allowed}")
    number = float(value)
    if not math.isfinite(number) or number > high or number < low or (low_open and number == low):
        raise ConfigError(f"{owner}.{field}={value!r} is out of range; allowed: {allowed}")
    return number


def check_int(owner: str, field: str, value: object, low: int, high: int) -> int:
    """Check that a config field is an integer (not a bool) in [low, high].

    Args:
        owner: name of the config class, for the message.
        field: name of the field.
        value: the value to check.
        low: smallest allowed value.
        high: largest allowed value.

    Returns:
        The value.

    Raises:
        ConfigError: naming the field, the value and the allowed range.
    """
    if type(value) is not int or not low <= value <= high:
        raise ConfigError(
            f"{owner}.{field}={value!r} is invalid; allowed: an integer in [{low}, {high}]"
        )
    return value


def check_choice(owner: str, field: str, value: object, choices: Collection[str]) -> None:
    """Check that a config field is one of a closed set of strings (a ``Literal``).

    Args:
        owner: name of the config class, for the message.
        field: name of the field.
        value: the value to check.
        choices: the allowed strings.

    Raises:
        ConfigError: naming the field, the value and the allowed values.
    """
    if type(value) is not str or value not in choices:
        allowed = ", ".join(repr(choice) for choice in choices)
        raise ConfigError(f"{owner}.{field}={value!r} is invalid; allowed: {allowed}")


def check_bool(owner: str, field: str, value: object) -> None:
    """Check that a config field is a bool.

    Args:
        owner: name of the config class, for the message.
        field: name of the field.
        value: the value to check.

    Raises:
        ConfigError: naming the field and the value.
    """
    if type(value) is not bool:
        raise ConfigError(f"{owner}.{field}={value!r} is invalid; allowed: True or False")
