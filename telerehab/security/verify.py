"""Check a side's CA, certificate and key before it opens a secure link: one line per fault."""

from __future__ import annotations

import datetime as dt
import stat
from dataclasses import dataclass
from pathlib import Path
from typing import Final

from cryptography import x509
from cryptography.exceptions import InvalidSignature, UnsupportedAlgorithm
from cryptography.hazmat.primitives import serialization
from cryptography.hazmat.primitives.asymmetric.types import PrivateKeyTypes
from cryptography.x509.oid import NameOID

from telerehab.errors import CertificateError
from telerehab.security.identity import Identity, common_name, parse_common_name

MAX_PEM_BYTES: Final = 1 << 20
"""Largest CA, certificate or key file read [bytes]; a PEM file is a few kB."""
_KEY_MODE_FORBIDDEN: Final = stat.S_IRWXG | stat.S_IRWXO


@dataclass(frozen=True, slots=True)
class VerifiedIdentity:
    """Proof that one side's TLS files were checked (only :func:`verify_identity` makes one).

    Attributes:
        common_name: the certificate's CN, ``<session>-<identity>``.
        identity: ``"therapist"`` or ``"patient"``.
        session_id: the session the certificate is for.
        not_after: when the certificate expires (UTC).
        ca_path: the CA certificate.
        cert_path: this side's certificate.
        key_path: this side's private key.
    """

    common_name: str
    identity: Identity
    session_id: str
    not_after: dt.datetime
    ca_path: Path
    cert_path: Path
    key_path: Path


def _fail(field: str, path: Path, reason: str) -> CertificateError:
    return CertificateError(f"{field} = {str(path)!r}: {reason}")


def _read(field: str, path: Path, what: str) -> bytes:
    if not path.exists():
        raise _fail(field, path, f"no such file (the {what})")
    if not path.is_file():
        raise _fail(field, path, f"not a file (the {what})")
    try:
        with path.open("rb") as fh:
            data = fh.read(MAX_PEM_BYTES + 1)
    except OSError as exc:
        raise _fail(field, path, f"cannot be read: {exc.strerror or exc}") from None
    if len(data) > MAX_PEM_BYTES:
        raise _fail(field, path, f"larger than {MAX_PEM_BYTES} bytes; not a PEM {what}")
    return data


def _load_cert(field: str, path: Path, what: str) -> x509.Certificate:
    data = _read(field, path, what)
    try:
        return x509.load_pem_x509_certificate(data)
    except ValueError:
        raise _fail(field, path, f"not a PEM certificate (the {what})") from None


def _common_name(cert: x509.Certificate) -> str:
    names = cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)
    value = names[0].value if len(names) == 1 else None
    return value if isinstance(value, str) else ""


def _check_dates(field: str, path: Path, cert: x509.Certificate, now: dt.datetime) -> None:
    if now < cert.not_valid_before_utc:
        raise _fail(
            field, path, f"not valid before {cert.not_valid_before_utc:%Y-%m-%d %H:%M} UTC "
            f"(now {now:%Y-%m-%d %H:%M} UTC; is this host's clock right?)"
        )
    if now > cert.not_valid_after_utc:
        raise _fail(
            field, path, f"expired on {cert.not_valid_after_utc:%Y-%m-%d %H:%M} UTC "
            "(issue new certificates with telerehab certs init)"
        )


def _is_ca(cert: x509.Certificate) -> bool:
    try:
        constraints = cert.extensions.get_extension_for_class(x509.BasicConstraints).value
    except x509.ExtensionNotFound:
        return False
    return constraints.ca


def _load_key(path: Path) -> PrivateKeyTypes:
    data = _read("key", path, "private key")
    mode = path.stat().st_mode
    if mode & _KEY_MODE_FORBIDDEN:
        raise _fail(
            "key", path, f"readable by others (mode {stat.S_IMODE(mode):04o}); "
            f"a private key must be the owner's only: chmod 600 {path}"
        )
    try:
        return serialization.load_pem_private_key(data, password=None)
    except TypeError:
        raise _fail("key", path, "encrypted with a password; the processes need it "
                    "unencrypted (protected by its file mode)") from None
    except ValueError:
        raise _fail("key", path, "not a PEM private key") from None
    except UnsupportedAlgorithm:
        raise _fail("key", path, "a private key of an unsupported type") from None


def verify_identity(
    ca_path: Path,
    cert_path: Path,
    key_path: Path,
    *,
    session_id: str,
    identity: Identity,
    now: dt.datetime | None = None,
) -> VerifiedIdentity:
    """Check that a side holds a valid certificate of ``identity`` for ``session_id``.

    Checked in this order, the first fault reported: the CA file exists, is a PEM certificate,
    is a CA, is valid now; the certificate exists, is a PEM certificate, is not a CA, was signed
    by the CA, is valid now, and its common name is ``<session_id>-<identity>`` (the message
    tells a wrong role from a wrong session); the key exists, is readable by its owner only,
    is an unencrypted PEM key, and is the certificate's key.

    Args:
        ca_path: the CA certificate (PEM).
        cert_path: this side's certificate (PEM).
        key_path: this side's private key (PEM, unencrypted, mode 0600 or stricter).
        session_id: the session this side runs.
        identity: the identity this side must have (``identity_of(role)``).
        now: the current time (UTC); default the system clock.

    Returns:
        The verified identity.

    Raises:
        CertificateError: one line, ``<field> = '<path>': <what is wrong>``, the field being
            ``ca``, ``cert`` or ``key``.
    """
    now = now or dt.datetime.now(dt.UTC)
    expected = common_name(session_id, identity)
    ca = _load_cert("ca", ca_path, "CA certificate")
    if not _is_ca(ca):
        raise _fail("ca", ca_path, "not a CA certificate (no CA basic constraint)")
    _check_dates("ca", ca_path, ca, now)
    cert = _load_cert("cert", cert_path, f"certificate of {expected}")
    if _is_ca(cert):
        raise _fail("cert", cert_path, "is a CA certificate; give this side's own certificate")
    try:
        cert.verify_directly_issued_by(ca)
    except (ValueError, TypeError, InvalidSignature):
        raise _fail(
            "cert", cert_path, f"not signed by the CA {str(ca_path)!r}; the two hosts must use "
            "certificates of the same CA"
        ) from None
    _check_dates("cert", cert_path, cert, now)
    name = _common_name(cert)
    if name != expected:
        parsed = parse_common_name(name)
        if parsed is None:
            why = f"CN {name!r} is not a telerehab session identity"
        elif parsed[0] == session_id:
            why = f"the {parsed[1]}'s certificate (CN {name!r}), wrong role for this side"
        else:
            why = f"a certificate of session {parsed[0]!r} (CN {name!r}), not of {session_id!r}"
        raise _fail("cert", cert_path, f"{why}; this side needs CN {expected!r}")
    key = _load_key(key_path)
    if key.public_key() != cert.public_key():
        raise _fail("key", key_path, f"not the private key of {str(cert_path)!r}")
    return VerifiedIdentity(
        common_name=name,
        identity=identity,
        session_id=session_id,
        not_after=cert.not_valid_after_utc,
        ca_path=ca_path,
        cert_path=cert_path,
        key_path=key_path,
    )
