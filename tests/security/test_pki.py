"""`telerehab certs init`: a CA and a session's therapist and patient certificates."""

from __future__ import annotations

import datetime as dt
import ipaddress
import stat
from pathlib import Path

import pytest
from cryptography import x509
from cryptography.x509.oid import NameOID

from telerehab.cli import main
from telerehab.errors import CertificateError, ConfigError
from telerehab.security import verify_identity
from telerehab.security.pki import init_pki

from .conftest import OTHER_SESSION, SESSION, Pki


def _cert(path: Path) -> x509.Certificate:
    return x509.load_pem_x509_certificate(path.read_bytes())


def _cn(cert: x509.Certificate) -> str:
    return str(cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value)


def test_certs_init_writes_a_ca_and_both_role_certificates_keys_owner_only(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = tmp_path / "certs"
    assert main(["certs", "init", str(folder), "--session", "ward-7", "--days", "30",
                 "--slave-host", "10.1.2.3", "--slave-host", "patient-pc.local"]) == 0
    out = capsys.readouterr().out
    assert "CA (made)" in out and "ward-7" in out
    names = sorted(p.name for p in folder.iterdir())
    assert names == ["ca.key", "ca.pem", "ward-7-patient.key", "ward-7-patient.pem",
                     "ward-7-therapist.key", "ward-7-therapist.pem"]
    for key in folder.glob("*.key"):
        assert stat.S_IMODE(key.stat().st_mode) == 0o600, key
    assert stat.S_IMODE(folder.stat().st_mode) == 0o700
    ca = _cert(folder / "ca.pem")
    therapist = _cert(folder / "ward-7-therapist.pem")
    patient = _cert(folder / "ward-7-patient.pem")
    assert (_cn(therapist), _cn(patient)) == ("ward-7-therapist", "ward-7-patient")
    for cert in (therapist, patient):
        cert.verify_directly_issued_by(ca)
        days = (cert.not_valid_after_utc - cert.not_valid_before_utc).total_seconds() / 86400
        assert 30.0 <= days <= 30.01
    san = patient.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert san.get_values_for_type(x509.IPAddress) == [ipaddress.ip_address("10.1.2.3")]
    assert san.get_values_for_type(x509.DNSName) == ["patient-pc.local"]
    assert ca.not_valid_after_utc > therapist.not_valid_after_utc


def test_a_second_session_reuses_the_folders_ca(pki: Pki) -> None:
    assert pki.main.ca_created and not pki.other.ca_created
    assert pki.main.ca_cert == pki.other.ca_cert
    ident = verify_identity(
        pki.other.ca_cert, pki.other.patient_cert, pki.other.patient_key,
        session_id=OTHER_SESSION, identity="patient",
    )
    assert ident.common_name == f"{OTHER_SESSION}-patient"


def test_certs_init_never_overwrites_a_sessions_files(pki: Pki) -> None:
    before = pki.main.patient_key.read_bytes()
    with pytest.raises(CertificateError, match="already exists"):
        init_pki(pki.main.folder, SESSION)
    assert pki.main.patient_key.read_bytes() == before


@pytest.mark.parametrize(
    ("session", "days", "hosts", "match"),
    [
        ("bad/session", 10, ("localhost",), "session_id"),
        ("ok", 0, ("localhost",), "days = 0"),
        ("ok", 5000, ("localhost",), "days = 5000"),
        ("ok", 10, ("tls/host",), "slave host"),
    ],
)
def test_certs_init_refuses_bad_arguments(
    tmp_path: Path, session: str, days: int, hosts: tuple[str, ...], match: str
) -> None:
    with pytest.raises(ConfigError, match=match):
        init_pki(tmp_path / "c", session, days=days, slave_hosts=hosts)
    assert not (tmp_path / "c" / "ca.pem").exists()


def test_a_certificate_never_outlives_the_ca(tmp_path: Path) -> None:
    now = dt.datetime.now(dt.UTC)
    init_pki(tmp_path, "old", now=now - dt.timedelta(days=3600))  # CA: 50 days left
    with pytest.raises(CertificateError, match="the CA expires on"):
        init_pki(tmp_path, "new", days=100)
