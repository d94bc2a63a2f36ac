"""The two identities of a session and the certificate common name that carries each."""

from typing import Final, Literal

from telerehab.link.endpoint import Role
from telerehab.link.keys import is_valid_session_id, validate_session_id

Identity = Literal["therapist", "patient"]
"""Who holds a certificate: the therapist's host runs the master, the patient's host the slave."""
IDENTITIES: Final[tuple[Identity, ...]] = ("therapist", "patient")

_IDENTITY_OF_ROLE: Final[dict[Role, Identity]] = {"master": "therapist", "slave": "patient"}


def identity_of(role: Role) -> Identity:
    """The identity whose certificate a side must hold.

    Args:
        role: ``"master"`` or ``"slave"``.

    Returns:
        ``"therapist"`` for the master, ``"patient"`` for the slave.
    """
    return _IDENTITY_OF_ROLE[role]


def common_name(session_id: str, identity: Identity) -> str:
    """The certificate common name (CN) of one identity of one session.

    Zenoh's access control matches peers by this name, so it is the identity: a certificate
    is valid for exactly one session and one role.

    Args:
        session_id: the session id (1-64 of ``[A-Za-z0-9_-]``).
        identity: ``"therapist"`` or ``"patient"``.

    Returns:
        ``"<session_id>-<identity>"``, e.g. ``"telerehab-patient"``.

    Raises:
        ConfigError: if the session id is invalid.
    """
    return f"{validate_session_id(session_id)}-{identity}"


def parse_common_name(name: str) -> tuple[str, Identity] | None:
    """Split a common name made by :func:`common_name` into (session id, identity).

    Args:
        name: a certificate's common name.

    Returns:
        ``(session_id, identity)``, or None if ``name`` is not of that form.
    """
    for identity in IDENTITIES:
        suffix = f"-{identity}"
        if name.endswith(suffix) and is_valid_session_id(name[: -len(suffix)]):
            return name[: -len(suffix)], identity
    return None
