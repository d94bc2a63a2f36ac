"""The link and clock sections shared by the master's and the slave's configuration."""

from __future__ import annotations

import datetime as dt
import json
import logging
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Final, Literal

from telerehab.errors import CertificateError, ConfigError
from telerehab.link.endpoint import Role
from telerehab.link.impairment import ImpairmentConfig
from telerehab.link.keys import is_valid_session_id
from telerehab.link.receiver import ReceiverConfig
from telerehab.link.zenoh_security import SECURE_PROTOCOL, ZenohSecurity
from telerehab.link.zenoh_transport import ZenohConfig
from telerehab.security import (
    VerifiedIdentity,
    identity_of,
    session_access_control,
    verify_identity,
)
from telerehab.timing.clock import ClockMode, check_wall_clock_steps
from telerehab.validation import bounded, check_fields

_LOG = logging.getLogger(__name__)

EXPIRY_WARNING_DAYS: Final = 30
"""A side starting with a certificate that expires sooner than this logs a warning [days]."""

DEFAULT_SLAVE_ENDPOINT = "tcp/127.0.0.1:7447"
"""Where the slave listens and the master connects unless the configs say otherwise."""


@dataclass(frozen=True, slots=True)
class NetworkConfig:
    """How a process joins the Zenoh network (peer mode, explicit endpoints).

    Attributes:
        mode: ``"peer"`` (default) or ``"client"`` (through a router).
        listen: endpoints to listen on, e.g. ``["tcp/127.0.0.1:7447"]``; loopback by default
            because this runs on a patient's host.
        connect: endpoints of the peer (or router) to connect to.
        multicast_scouting: discover peers by UDP multicast; off, so only the endpoints count.
        zenoh_config_file: a Zenoh JSON5 file for anything else (TLS, ACL, ...); "" for none.
            The fields above override the same keys of the file.
        low_latency: Zenoh's low-latency unicast transport (see
            :class:`~telerehab.link.zenoh_transport.ZenohConfig`); both sides must set it.
    """

    mode: Literal["peer", "client"] = "peer"
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    multicast_scouting: bool = False
    zenoh_config_file: str = ""
    low_latency: bool = False

    def zenoh(self) -> ZenohConfig:
        """The transport's configuration (validates the endpoints)."""
        return ZenohConfig(
            mode=self.mode,
            listen_endpoints=self.listen,
            connect_endpoints=self.connect,
            multicast_scouting=self.multicast_scouting,
            config_file=self.zenoh_config_file or None,
            subscriber_channel="fifo",
            low_latency=self.low_latency,
        )

    def __post_init__(self) -> None:
        check_fields(self)
        self.zenoh()


@dataclass(frozen=True, slots=True)
class SecurityConfig:
    """Mutual TLS and access control of the link; off, the link is what ``network`` makes it.

    On, a side presents ``cert`` (the session's therapist certificate on the master, the
    patient's on the slave: the common name ``<session_id>-therapist`` / ``-patient``), accepts
    only peers whose certificate ``ca`` signed, and Zenoh's access control lets the peer publish
    only its own stream of this session. Every endpoint must then be ``tls/``; a side whose
    files are missing or wrong refuses to start. Paths are taken from the config file's folder.

    Attributes:
        enabled: mutual TLS and access control on.
        ca: the CA certificate (PEM) both hosts trust.
        cert: this side's certificate (PEM).
        key: this side's private key (PEM, unencrypted, readable by its owner only).
        verify_name: the master checks that the slave's certificate names the host it dials
            (``telerehab certs init --slave-host``); off only where that name cannot be known.
    """

    enabled: bool = False
    ca: str = ""
    cert: str = ""
    key: str = ""
    verify_name: bool = True

    def __post_init__(self) -> None:
        check_fields(self)
        if self.enabled:
            for name in ("ca", "cert", "key"):
                if not getattr(self, name):
                    raise ConfigError(
                        f"{name} = '': with enabled = true, ca, cert and key must each name a "
                        "file"
                    )

    def resolved(self, base_dir: Path) -> SecurityConfig:
        """The same, with relative paths taken from ``base_dir`` (the config file's folder)."""

        def resolve(value: str) -> str:
            return str(base_dir / value) if value and not Path(value).is_absolute() else value

        return replace(self, ca=resolve(self.ca), cert=resolve(self.cert), key=resolve(self.key))


@dataclass(frozen=True, slots=True)
class LinkConfig:
    """One side's link: session, network, the impairment of its outgoing direction, deadlines.

    Attributes:
        session_id: the session; both sides must use the same (1-64 of [A-Za-z0-9_-]).
        network: Zenoh endpoints.
        impairment: delay, jitter and loss added to what this side *sends* (the master's
            impairment is the command direction, the slave's the feedback direction).
        late_after_s: a received message older than this counts as late [s].
        lockstep_peer_timeout_s: in lockstep, longest wall-clock wait for the peer's next frame
            before the run fails [s].
        start_timeout_s: longest wait for the peer to appear at start-up [s].
        security: mutual TLS and access control (off by default).
    """

    session_id: str = "telerehab"
    network: NetworkConfig = field(default_factory=NetworkConfig)
    impairment: ImpairmentConfig = field(default_factory=ImpairmentConfig)
    late_after_s: float = bounded(0.1, gt=0.0, le=3600.0)
    lockstep_peer_timeout_s: float = bounded(10.0, gt=0.0, le=3600.0)
    start_timeout_s: float = bounded(30.0, gt=0.0, le=86400.0)
    security: SecurityConfig = field(default_factory=SecurityConfig)

    def receiver(self, tick_period_s: float, peer_lost_after_s: float) -> ReceiverConfig:
        """How this side's receiver judges the peer's messages.

        Args:
            tick_period_s: the loop period [s].
            peer_lost_after_s: the side's own lost-link timeout (the slave's
                ``safety.watchdog_timeout_s``, the master's ``feedback_timeout_s``): a
                restarted peer's stream takes over after the current one is silent this long [s].
        """
        return ReceiverConfig(
            self.session_id,
            tick_period_s=tick_period_s,
            deadline_s=self.late_after_s,
            takeover_silence_s=peer_lost_after_s,
        )

    def __post_init__(self) -> None:
        check_fields(self)
        if not is_valid_session_id(self.session_id):
            raise ConfigError(
                f"session_id = {self.session_id!r}: must be 1-64 characters of [A-Za-z0-9_-]"
            )
        if self.security.enabled:
            self._check_secure_network()

    def _check_secure_network(self) -> None:
        """With security on, refuse every way of opening or offering a plain link."""
        net = self.network
        for name, endpoints in (("listen", net.listen), ("connect", net.connect)):
            for endpoint in endpoints:
                if not endpoint.startswith(f"{SECURE_PROTOCOL}/"):
                    raise ConfigError(
                        f"network.{name} = {list(endpoints)!r}: with security.enabled = true "
                        f"every endpoint must be '{SECURE_PROTOCOL}/<host>:<port>' "
                        f"({endpoint!r} is not; the link never falls back to a plain one)"
                    )
        if net.multicast_scouting:
            raise ConfigError(
                "network.multicast_scouting = true: with security.enabled = true it must be "
                "false (the peer is named by its endpoint, never discovered)"
            )


def verify_link_identity(
    link: LinkConfig, role: Role, now: dt.datetime | None = None
) -> VerifiedIdentity:
    """Check this side's CA, certificate and key for the link's session and this side's role.

    Args:
        link: a link with ``security.enabled``.
        role: this side.
        now: the current time (UTC); default the system clock.

    Returns:
        The verified identity.

    Raises:
        CertificateError: one line, ``link.security.<field> = '<path>': <what is wrong>``.
    """
    sec = link.security
    try:
        return verify_identity(
            Path(sec.ca),
            Path(sec.cert),
            Path(sec.key),
            session_id=link.session_id,
            identity=identity_of(role),
            now=now,
        )
    except CertificateError as exc:
        raise CertificateError(f"link.security.{exc}") from None


def secure_link_from_file(
    link: LinkConfig, role: Role, source: str, base_dir: Path | None
) -> LinkConfig:
    """A loaded link with its security paths resolved and its identity checked (if on).

    Args:
        link: the link section as loaded.
        role: the side the file configures.
        source: the file name, for error messages.
        base_dir: the file's folder, which relative paths are taken from (None: the cwd).

    Raises:
        CertificateError: ``<source>: link.security.<field> = '<path>': <what is wrong>``.
    """
    if not link.security.enabled:
        return link
    if base_dir is not None:
        link = replace(link, security=link.security.resolved(base_dir))
    try:
        verify_link_identity(link, role)
    except CertificateError as exc:
        raise CertificateError(f"{source}: {exc}") from None
    return link


def zenoh_config_for(link: LinkConfig, role: Role) -> ZenohConfig:
    """The transport configuration of one side; with security on, after checking its identity.

    Call it before anything else at start-up: a side whose certificate is wrong must not
    start at all, and never falls back to a plain link.

    Args:
        link: the side's link (after command-line overrides: the session may have changed).
        role: this side.

    Returns:
        The Zenoh configuration (with :class:`ZenohSecurity` when security is on).

    Raises:
        CertificateError: ``<role>: link.security.<field> = '<path>': <what is wrong>``.
    """
    network = link.network.zenoh()
    if not link.security.enabled:
        return network
    try:
        identity = verify_link_identity(link, role)
    except CertificateError as exc:
        raise CertificateError(f"{role}: {exc}") from None
    left = identity.not_after - dt.datetime.now(dt.UTC)
    if left < dt.timedelta(days=EXPIRY_WARNING_DAYS):
        _LOG.warning(
            "%s: certificate %s expires in %.1f days (%s UTC); the link closes then",
            role,
            identity.cert_path,
            left.total_seconds() / 86400.0,
            f"{identity.not_after:%Y-%m-%d %H:%M}",
        )
    _LOG.info("%s: mutual TLS as %s (CA %s)", role, identity.common_name, identity.ca_path)
    security = ZenohSecurity(
        root_ca_path=str(identity.ca_path),
        certificate_path=str(identity.cert_path),
        private_key_path=str(identity.key_path),
        access_control_json=json.dumps(session_access_control(link.session_id, role)),
        verify_name_on_connect=link.security.verify_name,
    )
    return replace(network, security=security)


@dataclass(frozen=True, slots=True)
class ClockConfig:
    """Which clock the loop runs on.

    Attributes:
        mode: ``"realtime"`` (the wall clock, absolute deadlines) or ``"lockstep"``
            (simulated time, deterministic, as fast as the machine allows).
        on_time_tolerance_s: real-time lateness still counted as on time [s].
        wall_clock_steps_s: **test only** (``telerehab experiment faults``): ``[at_s, jump_s]``
            jumps of this process's wall clock in session time (see
            :class:`~telerehab.timing.clock.WallClock`); honoured by the slave only, so a
            master config must leave it empty. Control never reads the wall clock.
    """

    mode: ClockMode = "realtime"
    on_time_tolerance_s: float = bounded(0.0005, ge=0.0, le=0.1)
    wall_clock_steps_s: tuple[tuple[float, float], ...] = ()

    def __post_init__(self) -> None:
        check_wall_clock_steps(self.wall_clock_steps_s)  # first: it names at_s and jump_s
        check_fields(self)


def with_overrides(
    link: LinkConfig,
    *,
    session_id: str | None = None,
    delay_ms: float | None = None,
    jitter_ms: float | None = None,
    loss: float | None = None,
) -> LinkConfig:
    """The link config with command-line overrides applied (None leaves a field alone).

    Args:
        link: the loaded config.
        session_id: ``--session``.
        delay_ms: ``--delay-ms``: fixed delay of the outgoing direction [ms].
        jitter_ms: ``--jitter-ms``: jitter of the outgoing direction [ms].
        loss: ``--loss``: Bernoulli loss probability of the outgoing direction, in [0, 1].

    Returns:
        The new config, validated.

    Raises:
        ConfigError: naming the option and the value if one is out of range.
    """
    imp = link.impairment
    try:
        if delay_ms is not None:
            imp = replace(imp, delay_s=delay_ms / 1e3)
        if jitter_ms is not None:
            imp = replace(imp, jitter_s=jitter_ms / 1e3)
        if loss is not None:
            imp = replace(imp, loss="bernoulli" if loss > 0.0 else "none", loss_prob=loss)
        if session_id is not None:
            return replace(link, session_id=session_id, impairment=imp)
        return replace(link, impairment=imp)
    except ConfigError as exc:
        raise ConfigError(f"command line: {exc}") from None
