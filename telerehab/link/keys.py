"""Key expressions of the link and the session-id rule: the only place keys are built."""

import re
from typing import Final

from telerehab.errors import ConfigError

KEY_PREFIX: Final = "telerehab"
"""First chunk of every key expression this package publishes or subscribes to."""

SESSION_ID_MIN_LEN: Final = 1
SESSION_ID_MAX_LEN: Final = 64
SESSION_ID_ALLOWED: Final = "1-64 characters of [A-Za-z0-9_-]"
"""Human-readable form of the session-id rule, quoted in error messages."""

_SESSION_ID_RE: Final = re.compile(r"[A-Za-z0-9_-]{1,64}")


def is_valid_session_id(value: object) -> bool:
    """Tell whether ``value`` is a valid session id.

    A session id is 1-64 characters of ``[A-Za-z0-9_-]``: it is one chunk of a key expression, so
    it can hold no ``/``, no wildcard (``*``, ``$``) and no whitespace.

    Args:
        value: anything.

    Returns:
        True if ``value`` is a ``str`` obeying the rule.
    """
    return type(value) is str and _SESSION_ID_RE.fullmatch(value) is not None


def validate_session_id(session_id: str) -> str:
    """Return ``session_id`` unchanged if valid.

    Args:
        session_id: candidate session id.

    Returns:
        The same session id.

    Raises:
        ConfigError: if it is not 1-64 characters of ``[A-Za-z0-9_-]``.
    """
    if not is_valid_session_id(session_id):
        raise ConfigError(f"session_id={session_id!r} is invalid; allowed: {SESSION_ID_ALLOWED}")
    return session_id


def command_key(session_id: str) -> str:
    """Key expression of the master→slave command stream.

    Args:
        session_id: the session id (validated).

    Returns:
        ``"telerehab/<session_id>/cmd"``.

    Raises:
        ConfigError: if the session id is invalid.
    """
    return f"{KEY_PREFIX}/{validate_session_id(session_id)}/cmd"


def feedback_key(session_id: str) -> str:
    """Key expression of the slave→master feedback stream.

    Args:
        session_id: the session id (validated).

    Returns:
        ``"telerehab/<session_id>/fb"``.

    Raises:
        ConfigError: if the session id is invalid.
    """
    return f"{KEY_PREFIX}/{validate_session_id(session_id)}/fb"
