"""The Rerun web viewer served over HTTP on a chosen address, as a child process."""

from __future__ import annotations

import ctypes
import importlib.util
import logging
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Final
from urllib.parse import quote

from telerehab.errors import ConfigError, TransportError

_LOG = logging.getLogger(__name__)


_PR_SET_PDEATHSIG: Final = 1  # <linux/prctl.h>


def _die_with_parent() -> None:
    """In the child, before exec: get SIGTERM when the parent dies, however it dies (Linux).

    A visualisation worker killed with SIGKILL then leaves no web server behind.
    """
    ctypes.CDLL(None).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)


def rerun_executable() -> Path:
    """The ``rerun`` binary that ships with rerun-sdk (the viewer and CLI).

    Raises:
        ConfigError: when neither the bundled binary nor one on ``PATH`` exists.
    """
    spec = importlib.util.find_spec("rerun_cli")
    if spec is not None and spec.submodule_search_locations:
        bundled = Path(next(iter(spec.submodule_search_locations))) / "rerun"
        if bundled.is_file():
            return bundled
    found = shutil.which("rerun")
    if found is None:
        raise ConfigError("the rerun viewer binary was not found (install rerun-sdk)")
    return Path(found)


def viewer_page_url(host: str, web_port: int, grpc_url: str) -> str:
    """The address to open in a browser: the web viewer, told where the data is."""
    return f"http://{host}:{web_port}/?url={quote(grpc_url, safe='')}"


def port_free(host: str, port: int) -> bool:
    """Whether ``host:port`` can be bound now (nobody listens there)."""
    with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as sock:
        try:
            sock.bind((host, port))
        except OSError:
            return False
        return True


def wait_listening(host: str, port: int, timeout_s: float) -> bool:
    """Whether a TCP server accepts connections on ``host:port`` within ``timeout_s`` [s]."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            with socket.create_connection((host, port), timeout=0.2):
                return True
        except OSError:
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.05)


class WebViewer:
    """The web viewer's HTML, JS and Wasm served by ``rerun --serve-web`` bound to ``bind``.

    ``rr.serve_web_viewer`` in rerun-sdk 0.41 takes no bind address and listens on every
    interface; the CLI takes ``--bind``, so the page is served by a child ``rerun`` process
    bound where the gRPC server is (loopback by default). It serves static files only: the
    data stays in the gRPC server the page connects to.

    Args:
        bind: IP address to listen on.
        web_port: HTTP port.
        grpc_url: the gRPC server the page connects to.
        start_timeout_s: how long to wait for it to listen [s].

    Raises:
        TransportError: it exited or did not listen in time (e.g. the port is taken).
    """

    def __init__(
        self, bind: str, web_port: int, grpc_url: str, *, start_timeout_s: float = 15.0
    ) -> None:
        self.bind = bind
        self.web_port = web_port
        self.grpc_url = grpc_url
        self._proc: subprocess.Popen[bytes] | None = None
        if not port_free(bind, web_port):
            raise TransportError(f"the Rerun web viewer's port {bind}:{web_port} is taken")
        self._proc = subprocess.Popen(
            [
                str(rerun_executable()),
                "--serve-web",
                "--bind",
                bind,
                "--web-viewer-port",
                str(web_port),
                grpc_url,
            ],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            # Its own session: Ctrl-C in the terminal does not stop it before the session
            # ends (the worker does, at close); it dies with the worker whatever happens.
            start_new_session=True,
            preexec_fn=_die_with_parent if sys.platform.startswith("linux") else None,
        )
        probe = "127.0.0.1" if bind in ("0.0.0.0", "::") else bind  # noqa: S104
        if not wait_listening(probe, web_port, start_timeout_s) or self._proc.poll() is not None:
            self.close()
            raise TransportError(
                f"the Rerun web viewer did not start listening on {bind}:{web_port} within "
                f"{start_timeout_s:.0f} s (port taken?)"
            )

    def close(self) -> None:
        """Stop the web server (idempotent)."""
        proc, self._proc = self._proc, None
        if proc is None:
            return
        proc.terminate()
        try:
            proc.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
