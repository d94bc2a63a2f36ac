"""SIGKILL a recorder at random instants: earlier episodes survive, the index stays consistent."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from telerehab.data import Dataset

from .recorder_proc import expected_table, planned_rows

ROOT = Path(__file__).resolve().parents[2]
PROC = Path(__file__).with_name("recorder_proc.py")
N_RUNS = 20
MAX_LOST_ROWS = 1000
"""1 s at 1 kHz: what the interrupted episode may lose."""


def _kill_at(dataset_path: Path, progress: Path, delay_s: float) -> tuple[int, int, int]:
    """Start a recorder, SIGKILL it ``delay_s`` after it is ready; its (started, rows, finished)."""
    proc = subprocess.Popen([sys.executable, str(PROC), str(dataset_path), str(progress)],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        assert proc.stdout.readline() == "ready\n", proc.stderr.read() if proc.stderr else ""
        time.sleep(delay_s)  # the random instant under test, not a wait for a condition
        proc.send_signal(signal.SIGKILL)
        assert proc.wait(timeout=30) == -signal.SIGKILL, proc.stderr.read() if proc.stderr else ""
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        for stream in (proc.stdout, proc.stderr):
            if stream is not None:
                stream.close()
    started, rows, finished = np.fromfile(progress, dtype=np.int64).tolist()
    return started, rows, finished


def _snapshot(folder: Path) -> tuple[bytes, tuple[int, int, int]]:
    """meta.json's bytes and signals.npz's (inode, size, mtime): unchanged means untouched."""
    st = os.stat(folder / "signals.npz")
    return (folder / "meta.json").read_bytes(), (st.st_ino, st.st_size, st.st_mtime_ns)


def _index_matches_folders(root: Path) -> None:
    """index.json against the meta.json files, read with plain json (not the package)."""
    index = json.loads((root / "index.json").read_text())["episodes"]
    metas = [json.loads((p / "meta.json").read_text())
             for p in sorted((root / "episodes").iterdir()) if not p.name.startswith(".")]
    assert [e["episode_id"] for e in index] == [m["episode_id"] for m in metas]
    for entry, meta in zip(index, metas, strict=True):
        for key in ("status", "rows", "participant", "modality", "trial", "sha256"):
            assert entry[key] == meta[key], (entry["episode_id"], key)


def _check_interrupted(dataset: Dataset, eid: str, appended: int) -> str:
    """The interrupted episode lost at most 1 s of rows, and the rows kept are the real ones."""
    info = dataset.info(eid)
    number = int(eid)
    if info.status == "complete":  # killed after finish() committed
        assert info.rows == appended == planned_rows(number)
    elif info.status == "recovered":
        assert appended - MAX_LOST_ROWS <= info.rows <= appended + 1, (info.rows, appended)
    else:
        assert info.status == "incomplete" and info.rows == 0, info
        assert appended <= MAX_LOST_ROWS, appended
        return info.status
    np.testing.assert_array_equal(dataset.load(eid).table(), expected_table(number, info.rows))
    return info.status


@pytest.mark.integration
def test_sigkill_at_random_instants_never_corrupts_the_dataset(tmp_path: Path) -> None:
    rng = np.random.default_rng(20260107)
    path = tmp_path / "ds"
    progress = tmp_path / "progress.i64"
    progress.write_bytes(bytes(24))
    verified: dict[str, tuple[bytes, tuple[int, int, int]] | None] = {}
    interrupted_status = []
    for run in range(N_RUNS):
        started, appended, finished = _kill_at(path, progress, float(rng.uniform(0.0, 0.4)))
        root_ids = set((path / "episodes").iterdir()) if (path / "episodes").exists() else set()
        if (path / "index.json").exists():  # before recovery: valid JSON, no entry without folder
            stale = json.loads((path / "index.json").read_text())["episodes"]
            assert {path / "episodes" / e["episode_id"] for e in stale} <= root_ids
        dataset = Dataset.open(path)
        for eid, snap in verified.items():  # recovery never touches a finished episode
            if snap is not None:
                assert _snapshot(dataset.episode_dir(eid)) == snap, (run, eid)
        for eid in dataset.episode_ids():
            if eid in verified:
                continue
            number = int(eid)
            if number < started or number == finished:
                info = dataset.info(eid)
                assert info.status == "complete", (run, info)
                np.testing.assert_array_equal(dataset.load(eid).table(),
                                              expected_table(number, planned_rows(number)))
            elif number == started:
                interrupted_status.append(_check_interrupted(dataset, eid, appended))
            else:  # killed in begin_episode, before the first row
                assert number == max(started, finished) + 1, (run, eid, started, finished)
                info = dataset.info(eid)
                assert info.status == "incomplete" and info.rows == 0, (run, info)
            status = dataset.info(eid).status
            folder = dataset.episode_dir(eid)
            verified[eid] = _snapshot(folder) if status in ("complete", "recovered") else None
        assert dataset.check() == [], run
        _index_matches_folders(path)
        assert not [p for p in (path / "episodes").iterdir() if p.name.startswith(".")]
    assert len(interrupted_status) >= N_RUNS // 4  # ~70 % of kills land inside a recording
    final = Dataset.open(path)
    assert final.repairs == ()
    loadable = [i.episode_id for i in final.episodes() if i.status in ("complete", "recovered")]
    assert len(loadable) > N_RUNS
    for eid in loadable:
        assert final.load(eid).rows > 0
