"""Mutual TLS and access control of a Zenoh session, as the Zenoh 1.10 configuration keys."""

import json
from dataclasses import dataclass
from typing import Final

from telerehab.errors import ConfigError

SECURE_PROTOCOL: Final = "tls"
"""The only link protocol a secure session accepts or opens."""


@dataclass(frozen=True, slots=True)
class ZenohSecurity:
    """A session that talks mutual TLS only, with access control.

    Build it from checked files (see :func:`telerehab.config.link.zenoh_config_for`); a
    :class:`~telerehab.link.zenoh_transport.ZenohConfig` holding one refuses any endpoint that
    is not ``tls/`` and multicast scouting, and its settings are written after the config file,
    so a file cannot weaken them.

    Attributes:
        root_ca_path: the CA certificate both sides trust (PEM).
        certificate_path: this side's certificate, presented when listening and connecting.
        private_key_path: this side's private key.
        access_control_json: the ``access_control`` section, one JSON object.
        verify_name_on_connect: check that the certificate of the peer this side dials names
            the host dialled.
    """

    root_ca_path: str
    certificate_path: str
    private_key_path: str
    access_control_json: str
    verify_name_on_connect: bool = True

    def __post_init__(self) -> None:
        """Validate the fields.

        Raises:
            ConfigError: naming the field and its value.
        """
        owner = type(self).__name__
        for name in ("root_ca_path", "certificate_path", "private_key_path"):
            value = getattr(self, name)
            if type(value) is not str or not value:
                raise ConfigError(f"{owner}.{name}={value!r} is invalid; allowed: a file path")
        try:
            acl = json.loads(self.access_control_json)
        except (TypeError, ValueError):
            acl = None
        if not isinstance(acl, dict) or acl.get("enabled") is not True:
            raise ConfigError(
                f"{owner}.access_control_json is invalid; allowed: one JSON object with "
                "enabled = true"
            )
        if type(self.verify_name_on_connect) is not bool:
            raise ConfigError(
                f"{owner}.verify_name_on_connect={self.verify_name_on_connect!r} is invalid; "
                "allowed: True or False"
            )

    def settings(self) -> tuple[tuple[str, str], ...]:
        """The (key, JSON5 value) pairs to insert into a ``zenoh.Config``."""
        tls = "transport/link/tls"
        values: tuple[tuple[str, object], ...] = (
            ("transport/link/protocols", [SECURE_PROTOCOL]),
            (f"{tls}/root_ca_certificate", self.root_ca_path),
            (f"{tls}/listen_certificate", self.certificate_path),
            (f"{tls}/listen_private_key", self.private_key_path),
            (f"{tls}/connect_certificate", self.certificate_path),
            (f"{tls}/connect_private_key", self.private_key_path),
            (f"{tls}/enable_mtls", True),
            (f"{tls}/verify_name_on_connect", self.verify_name_on_connect),
            (f"{tls}/close_link_on_expiration", True),
        )
        return (
            *((key, json.dumps(value)) for key, value in values),
            ("access_control", self.access_control_json),
        )
