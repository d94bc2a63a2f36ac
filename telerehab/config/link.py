"""The link and clock sections shared by the master's and the slave's configuration."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Literal

from telerehab.config.loader import bounded, check_bounds
from telerehab.errors import ConfigError
from telerehab.link.impairment import ImpairmentConfig
from telerehab.link.keys import is_valid_session_id
from telerehab.link.receiver import ReceiverConfig
from telerehab.link.zenoh_transport import ZenohConfig
from telerehab.timing.clock import ClockMode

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
    """

    mode: Literal["peer", "client"] = "peer"
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    multicast_scouting: bool = False
    zenoh_config_file: str = ""

    def zenoh(self) -> ZenohConfig:
        """The transport's configuration (validates the endpoints)."""
        return ZenohConfig(
            mode=self.mode,
            listen_endpoints=self.listen,
            connect_endpoints=self.connect,
            multicast_scouting=self.multicast_scouting,
            config_file=self.zenoh_config_file or None,
            subscriber_channel="fifo",
        )

    def __post_init__(self) -> None:
        self.zenoh()


@dataclass(frozen=True, slots=True)
class LinkConfig:
    """One side's link: session, network, the impairment of its outgoing direction, deadlines.

    Attributes:
        session_id: the session; both sides must use the same (1-64 of [A-Za-z0-9_-]).
        network: Zenoh endpoints.
        impairment: delay, jitter and loss added to what this side *sends* (the master's
            impairment is the command direction, the slave's the feedback direction).
        late_after_s: a received message older than this counts as late [s].
        watchdog_timeout_s: no valid message from the peer for this long is a lost link: the
            slave goes to safe hold, the master shows the link as down [s].
        lockstep_peer_timeout_s: in lockstep, longest wall-clock wait for the peer's next frame
            before the run fails [s].
        start_timeout_s: longest wait for the peer to appear at start-up [s].
    """

    session_id: str = "telerehab"
    network: NetworkConfig = field(default_factory=NetworkConfig)
    impairment: ImpairmentConfig = field(default_factory=ImpairmentConfig)
    late_after_s: float = bounded(0.1, gt=0.0, le=3600.0)
    watchdog_timeout_s: float = bounded(0.05, ge=0.002, le=10.0)
    lockstep_peer_timeout_s: float = bounded(10.0, gt=0.0, le=3600.0)
    start_timeout_s: float = bounded(30.0, gt=0.0, le=86400.0)

    def receiver(self, tick_period_s: float) -> ReceiverConfig:
        """How this side's receiver judges the peer's messages.

        Args:
            tick_period_s: the loop period [s].
        """
        return ReceiverConfig(
            self.session_id,
            tick_period_s=tick_period_s,
            deadline_s=self.late_after_s,
            takeover_silence_s=self.watchdog_timeout_s,
        )

    def __post_init__(self) -> None:
        check_bounds(self)
        if not is_valid_session_id(self.session_id):
            raise ConfigError(
                f"session_id = {self.session_id!r}: must be 1-64 characters of [A-Za-z0-9_-]"
            )


@dataclass(frozen=True, slots=True)
class ClockConfig:
    """Which clock the loop runs on.

    Attributes:
        mode: ``"realtime"`` (the wall clock, absolute deadlines) or ``"lockstep"``
            (simulated time, deterministic, as fast as the machine allows).
        on_time_tolerance_s: real-time lateness still counted as on time [s].
    """

    mode: ClockMode = "realtime"
    on_time_tolerance_s: float = bounded(0.0005, ge=0.0, le=0.1)

    def __post_init__(self) -> None:
        check_bounds(self)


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
