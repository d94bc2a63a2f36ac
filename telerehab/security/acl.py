"""The Zenoh access control of one side: its peer may only do what the peer's role needs.

Each side enforces, on its own Zenoh session, with ``default_permission = "deny"``:

* from the peer (matched by the common name of its certificate, so by role *and* session):
  ingress ``put`` only on the peer's own streams, ingress ``declare_subscriber`` only on this
  side's streams;
* to the peer: egress ``put`` only on this side's streams, egress ``declare_subscriber`` only
  on the peer's streams.

A side's streams are its real-time key (``telerehab/<session>/cmd`` for the master, ``.../fb``
for the slave) and its lockstep key (``telerehab/<session>/ls/cmd`` or ``.../ls/fb``). Anything
else is denied: a patient certificate cannot publish commands, a peer of another session (a
certificate of the same CA with another session's name) neither sends nor receives anything of
this one, queries and liveliness are refused. Without an egress ``declare_subscriber`` rule a
side's own subscribers would get nothing from the peer (references.md §6).
"""

from __future__ import annotations

from typing import Any, Final

from telerehab.link.endpoint import Role
from telerehab.link.keys import command_key, feedback_key
from telerehab.link.lockstep import lockstep_key
from telerehab.security.identity import common_name, identity_of

PEER_SUBJECT: Final = "session-peer"
"""Id of the one ACL subject: the peer's certificate common name."""

_OTHER: Final[dict[Role, Role]] = {"master": "slave", "slave": "master"}


def stream_keys(session_id: str, role: Role) -> list[str]:
    """The key expressions a side publishes on: real-time and lockstep.

    Args:
        session_id: the session id.
        role: the publishing side.
    """
    realtime = command_key(session_id) if role == "master" else feedback_key(session_id)
    return [realtime, lockstep_key(session_id, role)]


def session_access_control(session_id: str, role: Role) -> dict[str, Any]:
    """The ``access_control`` section of a side's Zenoh configuration.

    Args:
        session_id: the session this side runs.
        role: this side.

    Returns:
        A JSON-able mapping (Zenoh 1.10 schema: ``enabled``, ``default_permission``,
        ``rules``, ``subjects``, ``policies``).

    Raises:
        ConfigError: if the session id is invalid.
    """
    peer = _OTHER[role]
    mine, theirs = stream_keys(session_id, role), stream_keys(session_id, peer)
    rules = [
        ("peer-publishes", "ingress", "put", theirs),
        ("peer-subscribes", "ingress", "declare_subscriber", mine),
        ("we-publish", "egress", "put", mine),
        ("we-subscribe", "egress", "declare_subscriber", theirs),
    ]
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": [
            {
                "id": rule_id,
                "permission": "allow",
                "flows": [flow],
                "messages": [message],
                "key_exprs": keys,
            }
            for rule_id, flow, message, keys in rules
        ],
        "subjects": [
            {
                "id": PEER_SUBJECT,
                "cert_common_names": [common_name(session_id, identity_of(peer))],
                "link_protocols": ["tls"],
            }
        ],
        "policies": [
            {
                "id": "session",
                "rules": [rule[0] for rule in rules],
                "subjects": [PEER_SUBJECT],
            }
        ],
    }
