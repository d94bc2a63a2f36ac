"""``telerehab view``: open saved recordings in the Rerun viewer (a window, or a browser)."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

from telerehab.errors import ConfigError
from telerehab.viz.spec import DEFAULT_GRPC_PORT, DEFAULT_WEB_PORT
from telerehab.viz.web_viewer import rerun_executable, viewer_page_url


def has_display() -> bool:
    """Whether a native viewer window can open here (Linux: ``DISPLAY`` or ``WAYLAND_DISPLAY``)."""
    if not sys.platform.startswith("linux"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def headless_advice(paths: Sequence[Path]) -> str:
    """What to do on a host without a display."""
    files = " ".join(str(p) for p in paths)
    return (
        "telerehab view: no display on this host (DISPLAY and WAYLAND_DISPLAY are unset).\n"
        f"  - in a browser, from here: telerehab view --web {files}\n"
        f"    then open http://127.0.0.1:{DEFAULT_WEB_PORT} (from another machine: "
        f"ssh -L {DEFAULT_WEB_PORT}:127.0.0.1:{DEFAULT_WEB_PORT} "
        f"-L {DEFAULT_GRPC_PORT}:127.0.0.1:{DEFAULT_GRPC_PORT} this-host)\n"
        f"  - or copy the files to a machine with a display and run: rerun {files}\n"
        "    (pip install 'rerun-sdk>=0.41,<0.42'); files of one session open as one recording"
    )


def view_command(paths: Sequence[Path], *, web: bool = False, bind: str = "127.0.0.1") -> list[str]:
    """The ``rerun`` command line that opens ``paths`` (natively, or served to a browser)."""
    argv = [str(rerun_executable())]
    if web:
        argv += ["--serve-web", "--bind", bind, "--web-viewer-port", str(DEFAULT_WEB_PORT),
                 "--port", str(DEFAULT_GRPC_PORT)]
    return argv + [str(p) for p in paths]


def view_recordings(paths: Sequence[Path], *, web: bool = False, bind: str = "127.0.0.1") -> int:
    """Open saved ``.rrd`` files together in one viewer and wait until it is closed.

    Files that two processes of one session saved share a recording id, so they open as one
    recording.

    Args:
        paths: the files.
        web: serve them to a browser (gRPC server and web viewer bound to ``bind``) instead of
            opening a window; runs until Ctrl-C.
        bind: the address the web mode listens on.

    Returns:
        The viewer's exit code; 1 (with advice printed) when no display is available.

    Raises:
        ConfigError: a file does not exist.
    """
    missing = [str(p) for p in paths if not p.is_file()]
    if missing:
        raise ConfigError(f"telerehab view: no such file: {', '.join(missing)}")
    if not web and not has_display():
        print(headless_advice(paths), file=sys.stderr)
        return 1
    if web:
        grpc_url = f"rerun+http://{bind}:{DEFAULT_GRPC_PORT}/proxy"
        page = viewer_page_url(bind, DEFAULT_WEB_PORT, grpc_url)
        print(f"telerehab view: serving {len(paths)} file(s); open {page} (Ctrl-C to stop)",
              flush=True)
    proc = subprocess.Popen(view_command(paths, web=web, bind=bind))
    try:
        return proc.wait()
    except KeyboardInterrupt:
        proc.terminate()
        try:
            proc.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        return 130
