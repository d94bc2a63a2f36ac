"""Screenshot of the Rerun web viewer on a live session (``--rerun serve``), in headless Chromium.

Starts a real-time session on loopback — the slave with ``--rerun serve=GRPC,WEB`` (gRPC
server and web viewer bound to 127.0.0.1), the master with ``--rerun connect=`` to the slave's
server, so both processes stream into one recording — opens the viewer page in headless
Chromium (driven over the DevTools protocol on a pipe: no extra Python package), waits until
the viewer's canvas is up and its pixels show the 3-D scene and plotted time series (or
``--timeout-s`` passes), and saves a PNG.

    .venv/bin/python tools/screenshot_viewer.py --out runs/viewer.png

Exit codes: 0 saved, both views drawn; 1 saved, but a view was still empty at the deadline;
2 no Chromium (``apt-get install chromium``) or it failed.
"""

from __future__ import annotations

import argparse
import base64
import io
import json
import os
import select
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from telerehab.harness import Pair, loopback_endpoint, write_pair_configs
from telerehab.viz.web_viewer import viewer_page_url, wait_listening

CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")
SIDE_STOP_WAIT_S = 60.0
"""How long each side has after SIGTERM to stop its Rerun server and exit [s]."""


def find_chromium() -> str | None:
    """The first Chromium-like browser on PATH (or $CHROMIUM), None if there is none."""
    if os.environ.get("CHROMIUM"):
        return os.environ["CHROMIUM"]
    for name in CHROMIUM_NAMES:
        path = shutil.which(name)
        if path:
            return path
    return None


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        port: int = sock.getsockname()[1]
        return port


class DevTools:
    """The Chrome DevTools protocol over ``--remote-debugging-pipe`` (fd 3 in, fd 4 out)."""

    def __init__(self, chromium: str, url: str, width: int, height: int) -> None:
        to_chrome_r, self._to_chrome = os.pipe()
        self._from_chrome, from_chrome_w = os.pipe()
        flags = [
            "--headless=new",
            "--no-sandbox",
            "--no-first-run",
            "--disable-dev-shm-usage",
            "--use-angle=swiftshader",
            "--enable-unsafe-swiftshader",
            "--disable-background-timer-throttling",
            "--disable-renderer-backgrounding",
            "--disable-backgrounding-occluded-windows",
            "--remote-debugging-pipe",
            f"--window-size={width},{height}",
            url,
        ]
        self.proc = subprocess.Popen(
            ["sh", "-c", f'exec "$0" "$@" 3<&{to_chrome_r} 4>&{from_chrome_w}', chromium, *flags],
            pass_fds=(to_chrome_r, from_chrome_w),
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        os.close(to_chrome_r)
        os.close(from_chrome_w)
        self._buffer = b""
        self._next_id = 0

    def call(self, method: str, params: dict[str, Any] | None = None,
             session: str | None = None, timeout_s: float = 30.0) -> dict[str, Any]:
        """Send one command and return its result (events in between are skipped)."""
        self._next_id += 1
        message: dict[str, Any] = {"id": self._next_id, "method": method, "params": params or {}}
        if session is not None:
            message["sessionId"] = session
        os.write(self._to_chrome, json.dumps(message).encode() + b"\0")
        deadline = time.monotonic() + timeout_s
        while True:
            while b"\0" not in self._buffer:
                remaining = deadline - time.monotonic()
                ready, _, _ = select.select([self._from_chrome], [], [], max(remaining, 0.0))
                if not ready or self.proc.poll() is not None:
                    raise TimeoutError(f"chromium did not answer {method} within {timeout_s} s")
                chunk = os.read(self._from_chrome, 1 << 20)
                if not chunk:
                    raise ConnectionError("chromium closed the DevTools pipe")
                self._buffer += chunk
            raw, self._buffer = self._buffer.split(b"\0", 1)
            reply = json.loads(raw)
            if reply.get("id") == self._next_id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                result: dict[str, Any] = reply.get("result", {})
                return result

    def close(self) -> None:
        """Close the browser and the pipes."""
        try:
            self.call("Browser.close", timeout_s=5.0)
        except (TimeoutError, ConnectionError, RuntimeError, OSError):
            pass
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        for fd in (self._to_chrome, self._from_chrome):
            try:
                os.close(fd)
            except OSError:
                pass


@dataclass(frozen=True)
class ViewsSeen:
    """What a screenshot shows, judged from its pixels (the default blueprint's layout).

    Attributes:
        scene_px: pixels of the cabinet's wood colour in the 3-D view (left third).
        series_px: strongly coloured pixels (plotted lines, legend dots) in the time-series
            panels (middle): 0 while no series has data.
    """

    scene_px: int
    series_px: int

    @property
    def ok(self) -> bool:
        """Both the 3-D view and the time series have something drawn."""
        return self.scene_px >= 500 and self.series_px >= 1000


def judge(png: bytes) -> ViewsSeen:
    """Look for the 3-D scene and for plotted series in a screenshot of the default layout."""
    from PIL import Image

    image = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(np.int32)
    h, w, _ = image.shape
    scene = image[int(0.08 * h) : int(0.48 * h), int(0.13 * w) : int(0.40 * w)]
    r, g, b = scene[..., 0], scene[..., 1], scene[..., 2]
    wood = int(((r > 110) & (r - b > 50) & (g > 60)).sum())
    series = image[int(0.08 * h) : int(0.80 * h), int(0.40 * w) : int(0.81 * w)]
    coloured = int(((series.max(axis=2) - series.min(axis=2)) > 80).sum())
    return ViewsSeen(wood, coloured)


def screenshot(chromium: str, url: str, out: Path, *, width: int, height: int,
               timeout_s: float, poll_s: float) -> ViewsSeen:
    """Capture the viewer at ``url`` once its 3-D view and time series show data.

    After the viewer's canvas is up, a capture is taken every ``poll_s`` until both views show
    data or ``timeout_s`` passes; the last capture is saved to ``out``.
    """
    tools = DevTools(chromium, url, width, height)
    try:
        targets = tools.call("Target.getTargets")["targetInfos"]
        page = next(t for t in targets if t["type"] == "page")
        session = tools.call("Target.attachToTarget",
                             {"targetId": page["targetId"], "flatten": True})["sessionId"]
        deadline = time.monotonic() + timeout_s
        probe = "(document.getElementById('the_canvas_id') || {}).className || ''"
        while True:
            value = tools.call("Runtime.evaluate", {"expression": probe, "returnByValue": True},
                               session)["result"].get("value", "")
            if "visible" in str(value):
                break
            if time.monotonic() > deadline:
                raise TimeoutError(f"the viewer's canvas did not appear within {timeout_s} s")
            time.sleep(0.5)
        while True:
            time.sleep(poll_s)  # frames of a software-rendered viewer take a while
            data = base64.b64decode(
                tools.call("Page.captureScreenshot", {"format": "png"}, session,
                           timeout_s=120.0)["data"]
            )
            seen = judge(data)
            if seen.ok or time.monotonic() > deadline:
                break
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_bytes(data)
        return seen
    finally:
        tools.close()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default="runs/viewer.png", help="PNG to write")
    parser.add_argument("--timeout-s", type=float, default=180.0,
                        help="longest wait for the viewer to load and show data")
    parser.add_argument("--poll-s", type=float, default=5.0,
                        help="seconds between captures while waiting for data")
    parser.add_argument("--width", type=int, default=1280)
    parser.add_argument("--height", type=int, default=800)
    args = parser.parse_args(argv)
    # SIGTERM (e.g. from `timeout`) unwinds like Ctrl-C, so the session and browser are stopped.
    signal.signal(signal.SIGTERM, lambda signum, frame: sys.exit(143))
    chromium = find_chromium()
    if chromium is None:
        print("screenshot_viewer: no Chromium on PATH (Debian: apt-get install chromium; or set "
              "$CHROMIUM)", file=sys.stderr)
        return 2
    out = Path(args.out)
    with tempfile.TemporaryDirectory(prefix="telerehab-shot-") as tmp:
        folder = Path(tmp)
        grpc, web = free_port(), free_port()
        endpoint = loopback_endpoint()
        configs = write_pair_configs(folder, f"shot-{endpoint.rsplit(':', 1)[1]}",
                                     listen=[endpoint], connect=[endpoint])
        grpc_url = f"rerun+http://127.0.0.1:{grpc}/proxy"
        session_s = args.timeout_s + 120.0
        common = ["--clock", "realtime", "--duration-s", f"{session_s:.0f}"]
        pair = Pair(folder, configs)
        try:
            slave = pair.start("slave", [*common, "--rerun", f"serve={grpc},{web}"])
            pair.start("master", [*common, "--rerun", f"connect={grpc_url}"])
            if not wait_listening("127.0.0.1", web, 60.0):
                print(slave.log_text(), file=sys.stderr)
                print("screenshot_viewer: the web viewer did not start", file=sys.stderr)
                return 2
            url = viewer_page_url("127.0.0.1", web, grpc_url)
            print(f"screenshot_viewer: {url}", flush=True)
            try:
                seen = screenshot(chromium, url, out, width=args.width, height=args.height,
                                  timeout_s=args.timeout_s, poll_s=args.poll_s)
            except (TimeoutError, ConnectionError, RuntimeError, StopIteration) as exc:
                print(f"screenshot_viewer: {exc}", file=sys.stderr)
                return 2
        finally:
            pair.close(term_wait_s=SIDE_STOP_WAIT_S)
    print(f"screenshot_viewer: saved {out} (3-D scene {seen.scene_px} px, plotted series "
          f"{seen.series_px} px: {'both views drawn' if seen.ok else 'NOT all views drawn'})")
    return 0 if seen.ok else 1


if __name__ == "__main__":
    sys.exit(main())
