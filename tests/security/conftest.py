"""Shared fixtures of the secure-link tests: certificates made by `certs init`, secure configs."""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass
from pathlib import Path

import pytest

from telerehab.config.link import LinkConfig, NetworkConfig, SecurityConfig
from telerehab.link.endpoint import Role
from telerehab.security.pki import PkiFiles, init_pki

SESSION = "sec-main"
OTHER_SESSION = "sec-other"


@dataclass(frozen=True)
class Pki:
    """A clinic CA with two sessions, and a rogue CA that issued look-alike certificates."""

    main: PkiFiles  # SESSION, clinic CA
    other: PkiFiles  # OTHER_SESSION, same clinic CA
    rogue: PkiFiles  # SESSION names, another CA
    expired: PkiFiles  # SESSION, expired a week ago (its own CA, still valid)
    future: PkiFiles  # SESSION, valid from in ten days (its own CA)


@pytest.fixture(scope="package")
def pki(tmp_path_factory: pytest.TempPathFactory) -> Pki:
    root = tmp_path_factory.mktemp("pki")
    now = dt.datetime.now(dt.UTC)
    return Pki(
        main=init_pki(root / "clinic", SESSION),
        other=init_pki(root / "clinic", OTHER_SESSION),
        rogue=init_pki(root / "rogue", SESSION),
        expired=init_pki(root / "expired", SESSION, days=1, now=now - dt.timedelta(days=8)),
        future=init_pki(root / "future", SESSION, days=30, now=now + dt.timedelta(days=10)),
    )


def cert_and_key(files: PkiFiles, role: Role) -> tuple[Path, Path]:
    if role == "master":
        return files.therapist_cert, files.therapist_key
    return files.patient_cert, files.patient_key


def secure_link(
    files: PkiFiles,
    role: Role,
    *,
    listen: tuple[str, ...] = (),
    connect: tuple[str, ...] = (),
    session: str = SESSION,
) -> LinkConfig:
    """A link config with security on, holding ``role``'s certificate of ``files``."""
    cert, key = cert_and_key(files, role)
    return LinkConfig(
        session_id=session,
        network=NetworkConfig(listen=listen, connect=connect),
        security=SecurityConfig(
            enabled=True, ca=str(files.ca_cert), cert=str(cert), key=str(key)
        ),
    )


def secure_toml(
    role: Role,
    *,
    endpoint: str,
    ca: Path | str,
    cert: Path | str,
    key: Path | str,
    session: str = SESSION,
    multicast: bool = False,
) -> str:
    """A side's TOML with security on (the slave listens on ``endpoint``, the master dials it)."""
    listen, connect = ([endpoint], []) if role == "slave" else ([], [endpoint])
    operator = 'operator = "therapist"\n' if role == "master" else ""
    return (
        f"{operator}[link]\nsession_id = \"{session}\"\n"
        f"[link.network]\nlisten = {listen!r}\nconnect = {connect!r}\n"
        f"multicast_scouting = {str(multicast).lower()}\n"
        f"[link.security]\nenabled = true\nca = \"{ca}\"\ncert = \"{cert}\"\nkey = \"{key}\"\n"
    )
