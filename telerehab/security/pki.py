"""A small certificate authority: one CA, and per session a therapist and a patient certificate.

Files of a PKI folder (``telerehab certs init DIR --session SID``):

===========================  =================================================================
file                         what, who gets a copy
===========================  =================================================================
``ca.pem``                   the CA certificate: both hosts (public)
``ca.key``                   the CA private key (0600): **neither host**; keep it offline
``<SID>-therapist.pem/.key`` the therapist's certificate and key (0600): the master's host
``<SID>-patient.pem/.key``   the patient's certificate and key (0600): the slave's host
===========================  =================================================================

Keys are ECDSA P-256 (PKCS#8, unencrypted: the processes start unattended; the file mode is
the protection). A certificate's subject is ``O=telerehab, OU=<identity>, CN=<SID>-<identity>``
(:func:`telerehab.security.identity.common_name`); both carry the TLS server and client usages.
The patient's certificate also names the slave's host (subject alternative names), because the
master connects to the slave and checks the name it dialled. A folder's CA is reused by later
sessions, so one CA serves a clinic; existing files are never overwritten.
"""

from __future__ import annotations

import datetime as dt
import ipaddress
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Final

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from telerehab.errors import CertificateError, ConfigError
from telerehab.security.identity import IDENTITIES, Identity, common_name

CA_CERT_FILE: Final = "ca.pem"
CA_KEY_FILE: Final = "ca.key"
ORGANIZATION: Final = "telerehab"
CA_COMMON_NAME: Final = "telerehab session CA"
DEFAULT_DAYS: Final = 365
"""Default validity of a session's certificates [days]."""
MAX_DAYS: Final = 3650
CA_DAYS: Final = 3650
"""Validity of a new CA [days]; a certificate never outlives its CA."""
DEFAULT_SLAVE_HOSTS: Final = ("localhost", "127.0.0.1")
"""Names the patient's certificate is valid for unless others are given."""
BACKDATE: Final = dt.timedelta(minutes=5)
"""Certificates start this long before now, so a peer whose clock is slightly behind accepts."""


@dataclass(frozen=True, slots=True)
class PkiFiles:
    """What :func:`init_pki` wrote (or reused).

    Attributes:
        folder: the PKI folder.
        ca_cert: the CA certificate.
        ca_key: the CA private key.
        ca_created: whether the CA was made now (False: an existing one was reused).
        therapist_cert: the therapist's certificate.
        therapist_key: the therapist's private key.
        patient_cert: the patient's certificate.
        patient_key: the patient's private key.
        not_after: when both session certificates expire (UTC).
    """

    folder: Path
    ca_cert: Path
    ca_key: Path
    ca_created: bool
    therapist_cert: Path
    therapist_key: Path
    patient_cert: Path
    patient_key: Path
    not_after: dt.datetime


def role_file_names(session_id: str, identity: Identity) -> tuple[str, str]:
    """The certificate and key file names of one identity: ``<CN>.pem`` and ``<CN>.key``."""
    name = common_name(session_id, identity)
    return f"{name}.pem", f"{name}.key"


def _new_key() -> ec.EllipticCurvePrivateKey:
    return ec.generate_private_key(ec.SECP256R1())


def _key_usage(*, ca: bool) -> x509.KeyUsage:
    return x509.KeyUsage(
        digital_signature=True,
        content_commitment=False,
        key_encipherment=False,
        data_encipherment=False,
        key_agreement=False,
        key_cert_sign=ca,
        crl_sign=ca,
        encipher_only=False,
        decipher_only=False,
    )


def create_ca(
    *, now: dt.datetime, days: int = CA_DAYS
) -> tuple[ec.EllipticCurvePrivateKey, x509.Certificate]:
    """A new self-signed CA that may sign end-entity certificates only (path length 0).

    Args:
        now: the current time (UTC).
        days: validity [days].

    Returns:
        ``(private_key, certificate)``.
    """
    key = _new_key()
    name = x509.Name(
        [
            x509.NameAttribute(NameOID.ORGANIZATION_NAME, ORGANIZATION),
            x509.NameAttribute(NameOID.COMMON_NAME, CA_COMMON_NAME),
        ]
    )
    cert = (
        x509.CertificateBuilder()
        .subject_name(name)
        .issuer_name(name)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - BACKDATE)
        .not_valid_after(now + dt.timedelta(days=days))
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(_key_usage(ca=True), critical=True)
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()), critical=False)
        .sign(key, hashes.SHA256())
    )
    return key, cert


def _san(hosts: Sequence[str]) -> x509.SubjectAlternativeName:
    names: list[x509.GeneralName] = []
    for host in hosts:
        try:
            names.append(x509.IPAddress(ipaddress.ip_address(host)))
        except ValueError:
            names.append(x509.DNSName(host))
    return x509.SubjectAlternativeName(names)


def issue_certificate(
    ca_key: ec.EllipticCurvePrivateKey,
    ca_cert: x509.Certificate,
    session_id: str,
    identity: Identity,
    *,
    not_before: dt.datetime,
    not_after: dt.datetime,
    hosts: Sequence[str] = (),
) -> tuple[ec.EllipticCurvePrivateKey, x509.Certificate]:
    """A certificate for one identity of one session, signed by the CA.

    Args:
        ca_key: the CA's private key.
        ca_cert: the CA's certificate.
        session_id: the session id.
        identity: ``"therapist"`` or ``"patient"``.
        not_before: start of validity (UTC).
        not_after: end of validity (UTC).
        hosts: DNS names or IP addresses the certificate is valid for (the host that listens).

    Returns:
        ``(private_key, certificate)``.

    Raises:
        ConfigError: if the session id is invalid.
    """
    key = _new_key()
    subject = x509.Name(
        [
            x509.NameAttribute(NameOID.ORGANIZATION_NAME, ORGANIZATION),
            x509.NameAttribute(NameOID.ORGANIZATIONAL_UNIT_NAME, identity),
            x509.NameAttribute(NameOID.COMMON_NAME, common_name(session_id, identity)),
        ]
    )
    builder = (
        x509.CertificateBuilder()
        .subject_name(subject)
        .issuer_name(ca_cert.subject)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(not_before)
        .not_valid_after(not_after)
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(_key_usage(ca=False), critical=True)
        .add_extension(
            x509.ExtendedKeyUsage(
                [ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]
            ),
            critical=False,
        )
        .add_extension(
            x509.AuthorityKeyIdentifier.from_issuer_public_key(ca_key.public_key()), critical=False
        )
    )
    if hosts:
        builder = builder.add_extension(_san(hosts), critical=False)
    return key, builder.sign(ca_key, hashes.SHA256())


def write_private_key(path: Path, key: ec.EllipticCurvePrivateKey) -> None:
    """Write a PKCS#8 PEM key readable by its owner only (0600); never replace a file.

    Raises:
        CertificateError: the file exists or cannot be written.
    """
    data = key.private_bytes(
        serialization.Encoding.PEM,
        serialization.PrivateFormat.PKCS8,
        serialization.NoEncryption(),
    )
    _write_new(path, data, 0o600)


def write_certificate(path: Path, cert: x509.Certificate) -> None:
    """Write a PEM certificate (0644); never replace a file.

    Raises:
        CertificateError: the file exists or cannot be written.
    """
    _write_new(path, cert.public_bytes(serialization.Encoding.PEM), 0o644)


def _write_new(path: Path, data: bytes, mode: int) -> None:
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, mode)
    except FileExistsError:
        raise CertificateError(
            f"{path}: already exists; remove it first (never overwritten)"
        ) from None
    except OSError as exc:
        raise CertificateError(f"{path}: cannot be written: {exc}") from exc
    try:
        os.fchmod(fd, mode)  # the umask may have cleared bits of a certificate's 0644
        os.write(fd, data)
        os.fsync(fd)
    finally:
        os.close(fd)


def _load_ca(folder: Path) -> tuple[ec.EllipticCurvePrivateKey, x509.Certificate]:
    cert_path, key_path = folder / CA_CERT_FILE, folder / CA_KEY_FILE
    if not key_path.is_file():
        raise CertificateError(
            f"{cert_path}: exists but {key_path} does not; a folder's CA needs both"
        )
    try:
        cert = x509.load_pem_x509_certificate(cert_path.read_bytes())
        key = serialization.load_pem_private_key(key_path.read_bytes(), password=None)
    except (OSError, ValueError, TypeError) as exc:
        raise CertificateError(f"{folder}: cannot read the CA ({exc})") from exc
    if not isinstance(key, ec.EllipticCurvePrivateKey) or key.public_key() != cert.public_key():
        raise CertificateError(f"{key_path}: is not the key of {cert_path}")
    return key, cert


def init_pki(
    folder: str | os.PathLike[str],
    session_id: str,
    *,
    days: int = DEFAULT_DAYS,
    slave_hosts: Sequence[str] = DEFAULT_SLAVE_HOSTS,
    now: dt.datetime | None = None,
) -> PkiFiles:
    """Make (or reuse) the folder's CA and issue a session's therapist and patient certificates.

    Args:
        folder: the PKI folder (made if missing, 0700).
        session_id: the session the certificates are for.
        days: validity of the two certificates [days], 1 to 3650.
        slave_hosts: DNS names or IP addresses the master dials to reach the slave (put in the
            patient's certificate).
        now: the current time (UTC); default the system clock.

    Returns:
        The files.

    Raises:
        ConfigError: an invalid session id, ``days`` or host.
        CertificateError: a session file exists already, the CA cannot be read, or the CA
            expires before the certificates would.
    """
    if type(days) is not int or not 1 <= days <= MAX_DAYS:
        raise ConfigError(f"days = {days!r}: must be an integer in [1, {MAX_DAYS}]")
    hosts = tuple(slave_hosts)
    for host in hosts:
        if not host or any(c.isspace() or c in "/*" for c in host):
            raise ConfigError(f"slave host {host!r}: must be a DNS name or an IP address")
    now = now or dt.datetime.now(dt.UTC)
    root = Path(folder)
    names = {ident: role_file_names(session_id, ident) for ident in IDENTITIES}
    for cert_name, key_name in names.values():
        for name in (cert_name, key_name):
            if (root / name).exists():
                raise CertificateError(
                    f"{root / name}: already exists; session {session_id!r} has certificates "
                    "in this folder (remove them to issue new ones)"
                )
    try:
        root.mkdir(mode=0o700, parents=True, exist_ok=True)
    except OSError as exc:
        raise CertificateError(f"{root}: cannot make the folder: {exc}") from exc
    ca_created = not (root / CA_CERT_FILE).exists()
    if ca_created:
        ca_key, ca_cert = create_ca(now=now)
        write_private_key(root / CA_KEY_FILE, ca_key)
        write_certificate(root / CA_CERT_FILE, ca_cert)
    else:
        ca_key, ca_cert = _load_ca(root)
    not_after = now + dt.timedelta(days=days)
    if not_after > ca_cert.not_valid_after_utc:
        raise CertificateError(
            f"{root / CA_CERT_FILE}: the CA expires on {ca_cert.not_valid_after_utc:%Y-%m-%d}, "
            f"before certificates valid for {days} days would; ask for fewer days"
        )
    paths: dict[Identity, tuple[Path, Path]] = {}
    for ident, (cert_name, key_name) in names.items():
        key, cert = issue_certificate(
            ca_key,
            ca_cert,
            session_id,
            ident,
            not_before=now - BACKDATE,
            not_after=not_after,
            hosts=hosts if ident == "patient" else (),
        )
        write_private_key(root / key_name, key)
        write_certificate(root / cert_name, cert)
        paths[ident] = (root / cert_name, root / key_name)
    return PkiFiles(
        folder=root,
        ca_cert=root / CA_CERT_FILE,
        ca_key=root / CA_KEY_FILE,
        ca_created=ca_created,
        therapist_cert=paths["therapist"][0],
        therapist_key=paths["therapist"][1],
        patient_cert=paths["patient"][0],
        patient_key=paths["patient"][1],
        not_after=not_after,
    )
