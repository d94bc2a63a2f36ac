"""Where a process's visualisation goes: the ``--rerun`` spec, parsed and validated."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Final, Literal

from telerehab.errors import ConfigError

SinkMode = Literal["off", "spawn", "connect", "serve", "save"]
SINK_MODES: Final[tuple[SinkMode, ...]] = ("off", "spawn", "connect", "serve", "save")

DEFAULT_CONNECT_URL: Final = "rerun+http://127.0.0.1:9876/proxy"
"""Where ``connect`` sends to when no URL is given (a viewer or ``serve`` on this host)."""
DEFAULT_GRPC_PORT: Final = 9876
DEFAULT_WEB_PORT: Final = 9090
_URL_SCHEMES: Final = ("rerun://", "rerun+http://", "rerun+https://")

SPEC_CHOICES: Final = (
    "off | spawn | connect[=URL] | serve[=GRPC_PORT[,WEB_PORT]] | save=PATH "
    "(PATH may contain {role})"
)
"""The valid spellings, as error messages and ``--help`` show them."""


@dataclass(frozen=True, slots=True)
class SinkSpec:
    """A parsed ``--rerun`` value.

    Attributes:
        mode: where the data goes.
        url: the gRPC URL to send to (``connect``), ``rerun+http://HOST:PORT/proxy``.
        path: the ``.rrd`` file to write (``save``); ``{role}`` in it is replaced by the role.
        grpc_port: the gRPC server's port (``serve``).
        web_port: the web viewer's HTTP port (``serve``).
    """

    mode: SinkMode
    url: str = DEFAULT_CONNECT_URL
    path: Path | None = None
    grpc_port: int = DEFAULT_GRPC_PORT
    web_port: int = DEFAULT_WEB_PORT

    @property
    def enabled(self) -> bool:
        """Whether anything is logged at all."""
        return self.mode != "off"

    def for_role(self, role: str) -> SinkSpec:
        """This spec with ``{role}`` in a save path replaced by ``role``."""
        if self.path is None or "{role}" not in str(self.path):
            return self
        return SinkSpec("save", path=Path(str(self.path).replace("{role}", role)))

    def to_text(self) -> str:
        """The spec spelled as :func:`parse_sink_spec` reads it back."""
        if self.mode == "connect":
            return f"connect={self.url}"
        if self.mode == "save":
            return f"save={self.path}"
        if self.mode == "serve":
            return f"serve={self.grpc_port},{self.web_port}"
        return self.mode


def _port(spec: str, text: str) -> int:
    try:
        port = int(text)
    except ValueError:
        port = -1
    if not 1 <= port <= 65535:
        raise ConfigError(
            f"--rerun {spec!r}: port {text!r} must be an integer in [1, 65535]; "
            f"valid: {SPEC_CHOICES}"
        )
    return port


def parse_sink_spec(spec: str) -> SinkSpec:
    """Parse ``off|spawn|connect[=URL]|serve[=GRPC_PORT[,WEB_PORT]]|save=PATH``.

    Args:
        spec: the text, e.g. ``"save=runs/s1/{role}.rrd"`` or ``"connect=rerun+http://10.0.0.2:9876/proxy"``.

    Returns:
        The spec.

    Raises:
        ConfigError: naming the spec and the valid choices.
    """
    head, sep, arg = spec.strip().partition("=")
    if head not in SINK_MODES:
        raise ConfigError(f"--rerun {spec!r}: unknown mode {head!r}; valid: {SPEC_CHOICES}")
    if head in ("off", "spawn"):
        if sep:
            raise ConfigError(f"--rerun {spec!r}: {head} takes no value; valid: {SPEC_CHOICES}")
        return SinkSpec(head)
    if head == "connect":
        if not sep:
            return SinkSpec("connect")
        if not arg.startswith(_URL_SCHEMES) or not arg.rstrip("/").endswith("/proxy"):
            raise ConfigError(
                f"--rerun {spec!r}: the URL must look like rerun+http://HOST:PORT/proxy; "
                f"valid: {SPEC_CHOICES}"
            )
        return SinkSpec("connect", url=arg)
    if head == "save":
        if not arg:
            raise ConfigError(f"--rerun {spec!r}: save needs a path; valid: {SPEC_CHOICES}")
        return SinkSpec("save", path=Path(arg))
    if not sep:
        return SinkSpec("serve")
    ports = arg.split(",")
    if len(ports) > 2:
        raise ConfigError(f"--rerun {spec!r}: at most two ports; valid: {SPEC_CHOICES}")
    grpc_port = _port(spec, ports[0])
    web_port = _port(spec, ports[1]) if len(ports) == 2 else DEFAULT_WEB_PORT
    if web_port == grpc_port:
        raise ConfigError(f"--rerun {spec!r}: the two ports must differ; valid: {SPEC_CHOICES}")
    return SinkSpec("serve", grpc_port=grpc_port, web_port=web_port)
