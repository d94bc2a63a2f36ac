"""``telerehab view``: opens saved recordings; on a host without a display it says what to do."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from telerehab.viz.viewer import view_command


def _cli(args: list[str], tmp_path: Path) -> subprocess.CompletedProcess[str]:
    env = {"PATH": "/usr/bin:/bin", "HOME": str(tmp_path)}  # no DISPLAY, no WAYLAND_DISPLAY
    return subprocess.run([sys.executable, "-m", "telerehab.cli", "view", *args],
                          capture_output=True, text=True, env=env, timeout=60)


def test_without_a_display_it_prints_what_to_do(tmp_path: Path) -> None:
    files = [tmp_path / "slave.rrd", tmp_path / "master.rrd"]
    for f in files:
        f.write_bytes(b"")
    out = _cli([str(f) for f in files], tmp_path)
    assert out.returncode == 1
    assert "no display" in out.stderr
    assert f"telerehab view --web {files[0]} {files[1]}" in out.stderr
    assert f"rerun {files[0]} {files[1]}" in out.stderr


def test_a_missing_file_is_one_clear_error(tmp_path: Path) -> None:
    out = _cli([str(tmp_path / "nope.rrd")], tmp_path)
    assert out.returncode == 2
    assert "no such file" in out.stderr and "nope.rrd" in out.stderr


def test_the_viewer_command_opens_all_files_and_serves_on_loopback(tmp_path: Path) -> None:
    argv = view_command([Path("a.rrd"), Path("b.rrd")])
    assert Path(argv[0]).name == "rerun" and argv[1:] == ["a.rrd", "b.rrd"]
    web = view_command([Path("a.rrd")], web=True)
    assert web[web.index("--bind") + 1] == "127.0.0.1" and "--serve-web" in web
