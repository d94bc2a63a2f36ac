"""Damaged dataset files are refused with a message naming the file and the problem."""

from __future__ import annotations

import hashlib
import json
import re
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from telerehab.data import Dataset
from telerehab.errors import DatasetError

Damage = Callable[[Path], None]
"""Damages the files of episode 000002, whose folder it is given."""


def _meta(folder: Path) -> dict[str, object]:
    meta: dict[str, object] = json.loads((folder / "meta.json").read_text())
    return meta


def _write_meta(folder: Path, meta: dict[str, object]) -> None:
    (folder / "meta.json").write_text(json.dumps(meta))


def _rewrite_npz(folder: Path, edit: Callable[[dict[str, np.ndarray]], None]) -> None:
    """Rewrite signals.npz after ``edit`` and update meta.json's size and checksum to match,
    as a buggy writer would: only the content checks can catch it."""
    with np.load(folder / "signals.npz") as npz:
        arrays = {k: npz[k] for k in npz.files}
    edit(arrays)
    np.savez(folder / "signals.npz", **arrays)  # type: ignore[arg-type]
    data = (folder / "signals.npz").read_bytes()
    meta = _meta(folder)
    meta["sha256"] = hashlib.sha256(data).hexdigest()
    meta["data_bytes"] = len(data)
    _write_meta(folder, meta)


def _truncate_npz(folder: Path) -> None:
    path = folder / "signals.npz"
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def _flip_a_byte(folder: Path) -> None:
    path = folder / "signals.npz"
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0x40
    path.write_bytes(bytes(data))


def _truncate_npz_with_matching_checksum(folder: Path) -> None:
    _truncate_npz(folder)
    data = (folder / "signals.npz").read_bytes()
    meta = _meta(folder)
    meta["sha256"], meta["data_bytes"] = hashlib.sha256(data).hexdigest(), len(data)
    _write_meta(folder, meta)


def _short_column(arrays: dict[str, np.ndarray]) -> None:
    arrays["force_n"] = arrays["force_n"][:-1]


def _nan_time(arrays: dict[str, np.ndarray]) -> None:
    arrays["time_s"] = arrays["time_s"].copy()
    arrays["time_s"][5] = np.nan


def _time_backwards(arrays: dict[str, np.ndarray]) -> None:
    arrays["time_s"] = arrays["time_s"].copy()
    arrays["time_s"][7] = arrays["time_s"][6]


def _extra_and_missing_column(arrays: dict[str, np.ndarray]) -> None:
    arrays["surprise_m"] = arrays.pop("drawer_m")


def _int_column(arrays: dict[str, np.ndarray]) -> None:
    arrays["tick"] = arrays["tick"].astype(np.int64)


def _bad_field(key: str, value: object) -> Damage:
    def damage(folder: Path) -> None:
        meta = _meta(folder)
        meta[key] = value
        _write_meta(folder, meta)

    return damage


CASES: list[tuple[str, Damage, str, str]] = [
    ("truncated npz", _truncate_npz, "signals.npz", "truncated or extended"),
    ("flipped byte", _flip_a_byte, "signals.npz", "checksum mismatch"),
    ("truncated npz, checksum updated", _truncate_npz_with_matching_checksum, "signals.npz",
     "corrupt or truncated .npz"),
    ("wrong shape", lambda f: _rewrite_npz(f, _short_column), "signals.npz",
     r"column 'force_n' is float64 with shape \(299,\); expected float64 with shape \(300,\)"),
    ("wrong dtype", lambda f: _rewrite_npz(f, _int_column), "signals.npz",
     "column 'tick' is int64"),
    ("NaN timestamp", lambda f: _rewrite_npz(f, _nan_time), "signals.npz",
     "time column 'time_s' is not finite at row 5"),
    ("time not increasing", lambda f: _rewrite_npz(f, _time_backwards), "signals.npz",
     "time column 'time_s' does not increase strictly at row 7"),
    ("columns differ", lambda f: _rewrite_npz(f, _extra_and_missing_column), "signals.npz",
     "columns do not match meta.json; missing drawer_m; unexpected surprise_m"),
    ("missing npz", lambda f: (f / "signals.npz").unlink(), "signals.npz",
     "missing \\(meta.json says 'complete'\\)"),
    ("bad JSON", lambda f: (f / "meta.json").write_text('{"format": "telerehab.episode",'),
     "meta.json", "not valid JSON"),
    ("meta not an object", lambda f: (f / "meta.json").write_text("[1, 2]"), "meta.json",
     "expected a JSON object, got list"),
    ("missing meta", lambda f: (f / "meta.json").unlink(), "meta.json", "missing"),
    ("bad rows field", _bad_field("rows", "many"), "meta.json",
     "field 'rows' = 'many'; expected an integer >= 0"),
    ("bad status", _bad_field("status", "done"), "meta.json", "field 'status' = 'done'"),
    ("bad modality", _bad_field("modality", "xx"), "meta.json",
     "field 'modality' = 'xx'; expected one of rmkt, tmkt"),
    ("future version", _bad_field("format_version", 9), "meta.json", "field 'format_version'"),
    ("wrong episode id", _bad_field("episode_id", "000001"), "meta.json",
     "does not match its folder"),
]


@pytest.mark.parametrize(("damage", "file", "message"), [c[1:] for c in CASES],
                         ids=[c[0] for c in CASES])
def test_damaged_episode_files_are_refused(
    filled: tuple[Dataset, list[np.ndarray]], damage: Damage, file: str, message: str
) -> None:
    dataset, _ = filled
    folder = dataset.episode_dir("000002")
    assert dataset.check() == []
    damage(folder)
    path = re.escape(str(folder / file))
    with pytest.raises(DatasetError, match=f"^{path}: .*{message}"):
        if file == "meta.json":
            dataset.info("000002")
        dataset.load("000002")
    problems = dataset.check()
    assert any(p.path == folder / file and re.search(message, p.message) for p in problems), [
        str(p) for p in problems
    ]
    for eid in ("000001", "000003"):  # the neighbours still load
        assert dataset.load(eid).rows in (1234, 2)


def test_not_a_dataset_is_refused(tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match="dataset.json: missing, so .* is not a telerehab"):
        Dataset.open(tmp_path)
    (tmp_path / "dataset.json").write_text('{"format": "something else"}')
    with pytest.raises(DatasetError, match=r"dataset\.json: not a telerehab\.dataset file"):
        Dataset.open(tmp_path)
    with pytest.raises(DatasetError, match="no such dataset folder"):
        Dataset.open(tmp_path / "nope")
    with pytest.raises(DatasetError, match="already a dataset"):
        Dataset.create(tmp_path)
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("mine")
    with pytest.raises(DatasetError, match=r"not empty and not a dataset \(holds notes\.txt\)"):
        Dataset.create(tmp_path / "other")


def test_a_damaged_index_is_reported_by_check_and_rebuilt_by_open(
    filled: tuple[Dataset, list[np.ndarray]],
) -> None:
    dataset, _ = filled
    index = dataset.root / "index.json"
    good = index.read_bytes()
    index.write_text('{"format": "telerehab.dataset.index", "format_version": 1, "episodes": [')
    (problem,) = dataset.check()
    assert problem.path == index and "not valid JSON" in problem.message
    reopened = Dataset.open(dataset.root)
    assert len(reopened.repairs) == 1 and "index.json" in reopened.repairs[0]
    assert index.read_bytes() == good and reopened.check() == []


def test_a_stale_index_entry_is_one_problem_per_difference(
    filled: tuple[Dataset, list[np.ndarray]],
) -> None:
    dataset, _ = filled
    index = dataset.root / "index.json"
    obj = json.loads(index.read_text())
    obj["episodes"][1]["status"] = "recording"
    del obj["episodes"][2]
    obj["episodes"].append(dict(obj["episodes"][0], episode_id="000009"))
    index.write_text(json.dumps(obj))
    assert sorted(str(p) for p in dataset.check()) == sorted([
        f"{index}: episode 000002: status is 'recording', its meta.json says 'complete'",
        f"{index}: episode 000003 is missing from the index",
        f"{index}: lists episode 000009, which has no valid episodes/000009/meta.json",
    ])


def test_unexpected_entries_and_dead_recordings_are_problems(
    filled: tuple[Dataset, list[np.ndarray]],
) -> None:
    dataset, _ = filled
    (dataset.episodes_dir / "notes.txt").write_text("hello")
    meta = _meta(dataset.episode_dir("000003"))
    meta["status"] = "recording"  # as if its recorder had died before finishing
    _write_meta(dataset.episode_dir("000003"), meta)
    messages = {p.path.name: p.message for p in dataset.check()}
    assert messages["notes.txt"] == "unexpected entry (not an episode folder)"
    assert "left 'recording' by a recorder that is no longer running" in messages["meta.json"]
