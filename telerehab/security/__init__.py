"""The secure link: a small CA, role certificates, their checks and the Zenoh access control.

* :mod:`telerehab.security.identity` names the two identities (the therapist runs the master,
  the patient's host runs the slave) and the certificate common name of each for a session.
* :mod:`telerehab.security.pki` makes the CA and a session's two certificates
  (``telerehab certs init``).
* :mod:`telerehab.security.verify` checks a side's CA, certificate and key before it opens Zenoh.
* :mod:`telerehab.security.acl` is the Zenoh access control that lets each identity publish only
  its own stream of its own session.
"""

from telerehab.security.acl import session_access_control
from telerehab.security.identity import (
    IDENTITIES,
    Identity,
    common_name,
    identity_of,
    parse_common_name,
)
from telerehab.security.pki import PkiFiles, init_pki
from telerehab.security.verify import VerifiedIdentity, verify_identity

__all__ = [
    "IDENTITIES",
    "Identity",
    "PkiFiles",
    "VerifiedIdentity",
    "common_name",
    "identity_of",
    "init_pki",
    "parse_common_name",
    "session_access_control",
    "verify_identity",
]
