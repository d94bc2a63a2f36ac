"""``--rerun serve``: the web viewer loads in headless Chromium and draws the 3-D view and plots."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
TOOL = ROOT / "tools" / "screenshot_viewer.py"
_spec = importlib.util.spec_from_file_location("screenshot_viewer", TOOL)
assert _spec is not None and _spec.loader is not None
screenshot_viewer = importlib.util.module_from_spec(_spec)
sys.modules.setdefault("screenshot_viewer", screenshot_viewer)  # its dataclasses look it up
_spec.loader.exec_module(screenshot_viewer)


@pytest.mark.integration
@pytest.mark.slow
@pytest.mark.skipif(screenshot_viewer.find_chromium() is None,
                    reason="no Chromium on PATH (Debian: apt-get install chromium)")
def test_the_web_viewer_of_a_served_session_shows_the_scene_and_the_series(
    tmp_path: Path,
) -> None:
    png = tmp_path / "viewer.png"
    out = subprocess.run(
        [sys.executable, str(TOOL), "--out", str(png), "--timeout-s", "240"],
        capture_output=True, text=True, timeout=420, cwd=ROOT,
    )
    assert out.returncode == 0, out.stdout + out.stderr
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    seen = screenshot_viewer.judge(png.read_bytes())
    assert seen.ok, seen


def test_the_judge_tells_an_empty_viewer_from_one_with_data() -> None:
    import io

    import numpy as np
    from PIL import Image

    def png(image: np.ndarray) -> bytes:
        buffer = io.BytesIO()
        Image.fromarray(image.astype(np.uint8)).save(buffer, format="PNG")
        return buffer.getvalue()

    empty = np.full((800, 1280, 3), (13, 16, 17))
    assert not screenshot_viewer.judge(png(empty)).ok
    drawn = empty.copy()
    drawn[150:250, 300:400] = (184, 140, 97)  # the cabinet's wood, in the 3-D view
    for row in range(100, 600, 50):  # plotted lines in the series panels
        drawn[row : row + 2, 540:1000] = (44, 160, 44)
    seen = screenshot_viewer.judge(png(drawn))
    assert seen.ok, seen
