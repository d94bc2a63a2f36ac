"""A side whose secure config is incomplete or wrong refuses to start, with one line."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest
from cryptography.hazmat.primitives import serialization
from cryptography.hazmat.primitives.asymmetric import ec

from master.app import main as master_main
from slave.app import main as slave_main
from telerehab.cli import main
from telerehab.config.link import SecurityConfig, zenoh_config_for
from telerehab.errors import ConfigError
from telerehab.link.endpoint import Role
from telerehab.link.zenoh_security import ZenohSecurity
from telerehab.link.zenoh_transport import ZenohConfig

from .conftest import OTHER_SESSION, SESSION, Pki, cert_and_key, secure_link, secure_toml

ENDPOINT = "tls/127.0.0.1:7999"  # never opened: every case fails before Zenoh starts
ENCRYPTED_KEY = ec.generate_private_key(ec.SECP256R1()).private_bytes(
    serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
    serialization.BestAvailableEncryption(b"secret"),
)

Case = Callable[[Pki, Path], tuple[str, Path, list[str]]]


def _side(
    role: Role,
    pki_name: str = "main",
    *,
    cert_role: Role | None = None,
    key_from: str | None = None,
    ca_from: str | None = None,
    session: str = SESSION,
    endpoint: str = ENDPOINT,
    multicast: bool = False,
    args: tuple[str, ...] = (),
) -> Case:
    """A case: ``role``'s TOML with the files of the named PKIs (``Pki`` attribute names)."""

    def make(pki: Pki, folder: Path) -> tuple[str, Path, list[str]]:
        files = getattr(pki, pki_name)
        cert, _ = cert_and_key(files, cert_role or role)
        _, key = cert_and_key(getattr(pki, key_from) if key_from else files, role)
        ca = getattr(pki, ca_from).ca_cert if ca_from else files.ca_cert
        path = folder / f"{role}.toml"
        path.write_text(secure_toml(role, endpoint=endpoint, ca=ca, cert=cert, key=key,
                                    session=session, multicast=multicast))
        return role, path, list(args)

    return make


def _edited(base: Case, edit: Callable[[Pki, Path, Path], None]) -> Case:
    """A case made from ``base`` with its files then changed by ``edit(pki, folder, toml)``."""

    def make(pki: Pki, folder: Path) -> tuple[str, Path, list[str]]:
        role, path, args = base(pki, folder)
        edit(pki, folder, path)
        return role, path, args

    return make


def _set(key: str, value: str) -> Callable[[Pki, Path, Path], None]:
    def edit(pki: Pki, folder: Path, toml: Path) -> None:
        lines = [f'{key} = "{value}"' if line.startswith(f"{key} =") else line
                 for line in toml.read_text().splitlines()]
        toml.write_text("\n".join(lines) + "\n")

    return edit


def _own_copy_of_key(mode: int | None = None, content: bytes | None = None,
                     directory: bool = False) -> Callable[[Pki, Path, Path], None]:
    """Point the config at a copy of its key, then change the copy."""

    def edit(pki: Pki, folder: Path, toml: Path) -> None:
        original = pki.main.patient_key
        copy = folder / "copy.key"
        if directory:
            copy.mkdir()
        else:
            shutil.copy(original, copy)
            if content is not None:
                copy.write_bytes(content)
            copy.chmod(0o600 if mode is None else mode)
        _set("key", str(copy))(pki, folder, toml)

    return edit


CASES: dict[str, tuple[Case, str]] = {
    "missing CA file": (
        _edited(_side("slave"), _set("ca", "/nonexistent/ca.pem")),
        "link.security.ca = '/nonexistent/ca.pem': no such file (the CA certificate)",
    ),
    "missing certificate file": (
        _edited(_side("master"), _set("cert", "missing.pem")),
        "missing.pem': no such file",
    ),
    "key field empty": (
        _edited(_side("slave"), _set("key", "")),
        "link.security.key = '': with enabled = true, ca, cert and key must each name a file",
    ),
    "key is not a key": (
        _edited(_side("slave"), _own_copy_of_key(content=b"-----BEGIN PRIVATE KEY-----\nAAAA\n")),
        "copy.key': not a PEM private key",
    ),
    "key encrypted with a password": (
        _edited(_side("slave"), _own_copy_of_key(content=ENCRYPTED_KEY)),
        "copy.key': encrypted with a password",
    ),
    "key is a folder": (
        _edited(_side("slave"), _own_copy_of_key(directory=True)),
        "copy.key': not a file (the private key)",
    ),
    "key readable by others": (
        _edited(_side("slave"), _own_copy_of_key(mode=0o644)),
        "readable by others (mode 0644)",
    ),
    "key of another certificate": (
        _side("slave", key_from="other"),
        "not the private key of",
    ),
    "certificate not signed by the CA": (
        _side("slave", "rogue", ca_from="main"),
        "not signed by the CA",
    ),
    "CA file is a leaf certificate": (
        _edited(_side("slave"), lambda pki, f, toml: _set("ca", str(pki.main.patient_cert))(
            pki, f, toml)),
        "not a CA certificate",
    ),
    "wrong role: slave with the therapist's certificate": (
        _side("slave", cert_role="master"),
        f"the therapist's certificate (CN '{SESSION}-therapist'), wrong role for this side; "
        f"this side needs CN '{SESSION}-patient'",
    ),
    "wrong role: master with the patient's certificate": (
        _side("master", cert_role="slave"),
        "wrong role for this side",
    ),
    "wrong session in the file": (
        _side("slave", "other"),
        f"a certificate of session '{OTHER_SESSION}' (CN '{OTHER_SESSION}-patient'), "
        f"not of '{SESSION}'",
    ),
    "wrong session on the command line": (
        _side("master", args=("--session", OTHER_SESSION)),
        f"not of '{OTHER_SESSION}'; this side needs CN '{OTHER_SESSION}-therapist'",
    ),
    "expired certificate": (
        _side("slave", "expired"),
        "': expired on ",
    ),
    "certificate not yet valid": (
        _side("master", "future"),
        "': not valid before ",
    ),
    "plain tcp endpoint with security on": (
        _side("slave", endpoint="tcp/127.0.0.1:7999"),
        "link.network.listen = ['tcp/127.0.0.1:7999']: with security.enabled = true every "
        "endpoint must be 'tls/<host>:<port>'",
    ),
    "multicast scouting with security on": (
        _side("master", multicast=True),
        "link.network.multicast_scouting = true: with security.enabled = true it must be false",
    ),
}


@pytest.mark.parametrize("name", list(CASES))
def test_a_side_with_a_wrong_secure_config_refuses_with_one_line(
    name: str, pki: Pki, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    make, expected = CASES[name]
    role, config, args = make(pki, tmp_path)
    program = master_main if role == "master" else slave_main
    code = program(["--config", str(config), "--duration-s", "1", *args])
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert code == 2, captured
    assert len(lines) == 1, lines
    assert lines[0].startswith("telerehab: error: "), lines
    assert expected in lines[0], lines[0]
    assert captured.out == ""  # nothing ran: no statistics


def test_the_refusal_is_the_process_exit_code_and_its_only_output(
    pki: Pki, tmp_path: Path
) -> None:
    _, config, _ = _side("slave", cert_role="master")(pki, tmp_path)
    proc = subprocess.run(
        [sys.executable, "-m", "telerehab.cli", "slave", "--config", str(config)],
        capture_output=True, text=True, timeout=60,
    )
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert proc.stderr.count("\n") == 1 and "wrong role for this side" in proc.stderr


def test_config_check_reports_the_same_line(pki: Pki, tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    _, config, _ = _side("slave", "expired")(pki, tmp_path)
    assert main(["config", "check", str(config)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"telerehab: error: {config}: link.security.cert = ")
    assert "expired on" in err


def test_relative_paths_are_taken_from_the_config_files_folder(
    pki: Pki, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    shutil.copytree(pki.main.folder, tmp_path / "side" / "certs")
    toml = tmp_path / "side" / "slave.toml"
    toml.write_text(secure_toml("slave", endpoint=ENDPOINT, ca="certs/ca.pem",
                                cert=f"certs/{SESSION}-patient.pem",
                                key=f"certs/{SESSION}-patient.key"))
    assert main(["config", "check", str(toml)]) == 0, capsys.readouterr().err


def test_a_secure_transport_config_never_holds_a_plain_endpoint(pki: Pki) -> None:
    link = secure_link(pki.main, "slave", listen=("tls/127.0.0.1:7999",))
    secure = zenoh_config_for(link, "slave")
    assert isinstance(secure.security, ZenohSecurity)
    acl = json.loads(secure.security.access_control_json)
    assert acl["default_permission"] == "deny"
    assert acl["subjects"][0]["cert_common_names"] == [f"{SESSION}-therapist"]
    for bad in ({"listen_endpoints": ("tcp/127.0.0.1:7999",)},
                {"connect_endpoints": ("udp/127.0.0.1:7999",)},
                {"multicast_scouting": True}):
        with pytest.raises(ConfigError, match="with security on"):
            ZenohConfig(**{"mode": "peer", "listen_endpoints": (), "connect_endpoints": (),
                           "security": secure.security, **bad})  # type: ignore[arg-type]


def test_security_off_is_todays_link(pki: Pki) -> None:
    assert SecurityConfig().enabled is False
    link = secure_link(pki.main, "slave", listen=("tls/127.0.0.1:7999",))
    from dataclasses import replace

    plain = replace(link, security=SecurityConfig(),
                    network=replace(link.network, listen=("tcp/127.0.0.1:7999",)))
    assert zenoh_config_for(plain, "slave").security is None
