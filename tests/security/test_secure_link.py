"""Real Zenoh sessions on loopback: who may connect, publish and listen on a secure link.

The slave and the legitimate master are built from the product's configs
(:func:`~telerehab.config.link.zenoh_config_for`); the intruders are plain Zenoh sessions
configured as an outsider would, by hand. Each negative check runs while the legitimate
stream flows and ends when the legitimate side has received its share (so the intruder had
the same chance), never after a sleep.
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from contextlib import ExitStack
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest
import zenoh

from telerehab.config.link import zenoh_config_for
from telerehab.link.codec import decode_command, decode_feedback, encode
from telerehab.link.keys import command_key, feedback_key
from telerehab.link.messages import SCHEMA_VERSION, CommandMsg, FeedbackMsg
from telerehab.link.zenoh_transport import build_zenoh_config
from telerehab.security.pki import init_pki
from tests.teleop.procs import free_port

from .conftest import OTHER_SESSION, SESSION, Pki, secure_link

pytestmark = pytest.mark.integration

LEGIT_EPOCH = 1
INTRUDER_EPOCH = 666
ROUNDS = 40
"""Messages each side sends during a check; the check ends when the legitimate ones are in."""
DEADLINE_S = 15.0


def _command(seq: int, epoch: int, session: str = SESSION) -> bytes:
    return encode(CommandMsg(SCHEMA_VERSION, session, seq, seq, seq * 1e-3, time.time_ns(),
                             0.01, 0.0, 0.0, 0.0, 1, epoch))


def _feedback(seq: int) -> bytes:
    return encode(FeedbackMsg(SCHEMA_VERSION, SESSION, seq, seq, seq * 1e-3, time.time_ns(),
                              1.0, 0.01, 0.0, 0.01, 0.0, 0.0, 0, LEGIT_EPOCH))


def _raw_config(connect: str, *, ca: Path | None = None, cert: Path | None = None,
                key: Path | None = None) -> zenoh.Config:
    """An intruder's session: no access control, whatever TLS files it holds."""
    settings: dict[str, Any] = {
        "mode": "peer",
        "connect/endpoints": [connect],
        "listen/endpoints": [],
        "scouting/multicast/enabled": False,
    }
    tls = "transport/link/tls"
    if ca is not None:
        settings[f"{tls}/root_ca_certificate"] = str(ca)
    if cert is not None and key is not None:
        settings[f"{tls}/enable_mtls"] = True
        for side in ("connect", "listen"):
            settings[f"{tls}/{side}_certificate"] = str(cert)
            settings[f"{tls}/{side}_private_key"] = str(key)
    config = zenoh.Config()
    for name, value in settings.items():
        config.insert_json5(name, json.dumps(value))
    return config


def _wait(pred: Any, what: str, timeout_s: float = DEADLINE_S) -> None:
    deadline = time.monotonic() + timeout_s
    while not pred():
        if time.monotonic() > deadline:
            raise AssertionError(f"not within {timeout_s} s: {what}")
        time.sleep(0.005)


def _drain(sub: Any) -> list[zenoh.Sample]:
    return list(iter(sub.try_recv, None))


class Secure:
    """A secure slave listening on loopback, and its legitimate master connected."""

    def __init__(self, stack: ExitStack, pki: Pki, *, access_control: bool = True) -> None:
        self.endpoint = f"tls/127.0.0.1:{free_port()}"
        slave_link = secure_link(pki.main, "slave", listen=(self.endpoint,))
        master_link = secure_link(pki.main, "master", connect=(self.endpoint,))
        slave_config = zenoh_config_for(slave_link, "slave")
        if not access_control:  # the control experiment only: TLS as is, everything allowed
            assert slave_config.security is not None
            open_acl = ('{"enabled": true, "default_permission": "allow", '
                        '"rules": [], "subjects": [], "policies": []}')
            slave_config = replace(slave_config, security=replace(
                slave_config.security, access_control_json=open_acl))
        self.slave = _open(stack, build_zenoh_config(slave_config))
        self.slave_cmd = self.slave.declare_subscriber(
            command_key(SESSION), zenoh.handlers.FifoChannel(10_000))
        self.slave_fb = self.slave.declare_publisher(feedback_key(SESSION))
        self.master = _open(stack, build_zenoh_config(zenoh_config_for(master_link, "master")))
        self.master_fb = self.master.declare_subscriber(
            feedback_key(SESSION), zenoh.handlers.FifoChannel(10_000))
        self.master_cmd = self.master.declare_publisher(command_key(SESSION))
        _wait(lambda: self.master_cmd.matching_status.matching, "the master sees the slave")
        _wait(lambda: self.slave_fb.matching_status.matching, "the slave sees the master")

    def peers(self) -> int:
        return len(list(self.slave.info.peers_zid()))


def _open(stack: ExitStack, config: zenoh.Config) -> zenoh.Session:
    session = zenoh.open(config)
    stack.callback(session.close)
    return session


@pytest.fixture
def secure(pki: Pki) -> Iterator[Secure]:
    with ExitStack() as stack:
        yield Secure(stack, pki)


def _commands_reaching_the_slave(secure: Secure, intruder: zenoh.Session,
                                 session: str = SESSION) -> list[int]:
    """Both masters send ROUNDS commands interleaved; the epochs of what the slave got.

    Ends when every legitimate command has arrived (the intruder's had as long).
    """
    publisher = intruder.declare_publisher(command_key(SESSION))
    epochs: list[int] = []
    for seq in range(ROUNDS):
        publisher.put(_command(seq, INTRUDER_EPOCH, session))
        secure.master_cmd.put(_command(seq, LEGIT_EPOCH))
        epochs += [decode_command(s.payload.to_bytes()).epoch for s in _drain(secure.slave_cmd)]
        time.sleep(0.002)  # pace the stream like a control loop, not to wait for a result

    def legit_all_in() -> bool:
        epochs.extend(decode_command(s.payload.to_bytes()).epoch
                      for s in _drain(secure.slave_cmd))
        return epochs.count(LEGIT_EPOCH) >= ROUNDS

    _wait(legit_all_in, "the legitimate commands reach the slave")
    return epochs


def _feedback_seen_by(secure: Secure, intruder: zenoh.Session) -> list[str]:
    """The slave sends ROUNDS feedback messages; the keys the intruder's catch-all received."""
    catch_all = intruder.declare_subscriber("telerehab/**", zenoh.handlers.FifoChannel(10_000))
    own = intruder.declare_subscriber(feedback_key(SESSION), zenoh.handlers.FifoChannel(10_000))
    got: list[int] = []
    for seq in range(ROUNDS):
        secure.slave_fb.put(_feedback(seq))
        got += [decode_feedback(s.payload.to_bytes()).seq for s in _drain(secure.master_fb)]
        time.sleep(0.002)

    def legit_all_in() -> bool:
        got.extend(decode_feedback(s.payload.to_bytes()).seq for s in _drain(secure.master_fb))
        return len(got) >= ROUNDS

    _wait(legit_all_in, "the feedback reaches the legitimate master")
    return [str(s.key_expr) for s in _drain(catch_all) + _drain(own)
            if not str(s.key_expr).endswith("/cmd")]  # minus what the intruder put itself


@pytest.mark.parametrize("credentials", ["none", "server-check-only", "rogue-ca"])
def test_a_peer_without_a_valid_certificate_cannot_connect(
    secure: Secure, pki: Pki, credentials: str
) -> None:
    files: dict[str, dict[str, Path]] = {
        "none": {},  # plain TLS client trusting nothing it can verify
        "server-check-only": {"ca": pki.main.ca_cert},  # trusts the CA, holds no certificate
        "rogue-ca": {"ca": pki.rogue.ca_cert, "cert": pki.rogue.therapist_cert,
                     "key": pki.rogue.therapist_key},  # a look-alike from another CA
    }
    with zenoh.open(_raw_config(secure.endpoint, **files[credentials])) as intruder:
        epochs = _commands_reaching_the_slave(secure, intruder)
        assert list(intruder.info.peers_zid()) == []
    assert epochs.count(INTRUDER_EPOCH) == 0
    assert secure.peers() == 1  # the master only


def test_a_plain_tcp_peer_cannot_connect_to_a_secure_slave(secure: Secure) -> None:
    tcp = secure.endpoint.replace("tls/", "tcp/")
    with zenoh.open(_raw_config(tcp)) as intruder:
        epochs = _commands_reaching_the_slave(secure, intruder)
        assert list(intruder.info.peers_zid()) == []
    assert epochs.count(INTRUDER_EPOCH) == 0


def test_a_peer_with_the_patient_certificate_cannot_publish_commands(
    secure: Secure, pki: Pki
) -> None:
    config = _raw_config(secure.endpoint, ca=pki.main.ca_cert, cert=pki.main.patient_cert,
                         key=pki.main.patient_key)
    with zenoh.open(config) as intruder:
        _wait(lambda: secure.peers() == 2, "the intruder's TLS link is up (access control, "
              "not TLS, is what stops it)")
        epochs = _commands_reaching_the_slave(secure, intruder)
    assert epochs.count(LEGIT_EPOCH) >= ROUNDS
    assert epochs.count(INTRUDER_EPOCH) == 0


def test_the_check_detects_commands_that_do_arrive(pki: Pki) -> None:
    """Control: the same intruder does reach a slave with mutual TLS but no access control."""
    with ExitStack() as stack:
        secure = Secure(stack, pki, access_control=False)
        config = _raw_config(secure.endpoint, ca=pki.main.ca_cert, cert=pki.main.patient_cert,
                             key=pki.main.patient_key)
        intruder = _open(stack, config)
        _wait(lambda: secure.peers() == 2, "the intruder's TLS link is up")
        epochs = _commands_reaching_the_slave(secure, intruder)

        def intruder_all_in() -> bool:
            epochs.extend(decode_command(s.payload.to_bytes()).epoch
                          for s in _drain(secure.slave_cmd))
            return epochs.count(INTRUDER_EPOCH) >= ROUNDS

        _wait(intruder_all_in, "the intruder's commands reach a slave without access control")


def test_a_peer_of_another_session_sees_and_drives_nothing_of_this_one(
    secure: Secure, pki: Pki
) -> None:
    # A valid therapist of another session, same CA: its TLS link comes up.
    config = _raw_config(secure.endpoint, ca=pki.other.ca_cert, cert=pki.other.therapist_cert,
                         key=pki.other.therapist_key)
    with zenoh.open(config) as intruder:
        _wait(lambda: secure.peers() == 2, "the other session's TLS link is up")
        seen = _feedback_seen_by(secure, intruder)
        epochs = _commands_reaching_the_slave(secure, intruder, session=OTHER_SESSION)
    assert seen == []
    assert epochs.count(INTRUDER_EPOCH) == 0


def test_the_other_sessions_own_secure_master_also_gets_nothing(
    secure: Secure, pki: Pki
) -> None:
    """The other session's real master config, pointed at this slave by mistake."""
    link = secure_link(pki.other, "master", connect=(secure.endpoint,), session=OTHER_SESSION)
    with zenoh.open(build_zenoh_config(zenoh_config_for(link, "master"))) as other:
        _wait(lambda: secure.peers() == 2, "the other session's TLS link is up")
        seen = _feedback_seen_by(secure, other)
    assert seen == []


def test_the_master_refuses_a_slave_whose_certificate_names_another_host(
    tmp_path: Path,
) -> None:
    files = init_pki(tmp_path, SESSION, slave_hosts=("10.9.9.9",))  # not the host dialled
    endpoint = f"tls/127.0.0.1:{free_port()}"
    slave_link = secure_link(files, "slave", listen=(endpoint,))
    master_link = secure_link(files, "master", connect=(endpoint,))
    lax_link = replace(master_link, security=replace(master_link.security, verify_name=False))
    with ExitStack() as stack:
        slave = _open(stack, build_zenoh_config(zenoh_config_for(slave_link, "slave")))
        commands = slave.declare_subscriber(command_key(SESSION), zenoh.handlers.FifoChannel(10))
        strict = _open(stack, build_zenoh_config(zenoh_config_for(master_link, "master")))
        lax = _open(stack, build_zenoh_config(zenoh_config_for(lax_link, "master")))
        strict_pub = strict.declare_publisher(command_key(SESSION))
        lax_pub = lax.declare_publisher(command_key(SESSION))
        # Control: without the name check the same certificates connect.
        _wait(lambda: lax_pub.matching_status.matching, "the lax master reaches the slave")
        assert not strict_pub.matching_status.matching
        assert list(strict.info.peers_zid()) == []
        assert len(list(slave.info.peers_zid())) == 1
        commands.undeclare()
