"""Checking a dataset without modifying it: every inconsistency, one :class:`Problem` each."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from telerehab.data._fs import folder_lock
from telerehab.data.episode import DATA_FILE, META_FILE, read_signals
from telerehab.data.layout import (
    DATASET_FILE,
    EPISODES_DIR,
    INDEX_FIELDS,
    INDEX_FILE,
    LOCK_FILE,
    check_dataset_json,
    episode_folders,
    index_entry,
    is_live,
    read_index,
    read_info,
)
from telerehab.data.meta import LOADABLE, is_episode_id
from telerehab.errors import DatasetError


@dataclass(frozen=True)
class Problem:
    """One inconsistency found by :meth:`Dataset.check`.

    Attributes:
        path: the file (or folder) at fault.
        message: what is wrong with it.
    """

    path: Path
    message: str

    def __str__(self) -> str:
        return f"{self.path}: {self.message}"


def _problem(exc: DatasetError, *paths: Path) -> Problem:
    """A Problem from an error whose message starts with one of ``paths``."""
    text = str(exc)
    for p in paths:
        if text.startswith(f"{p}: "):
            return Problem(p, text[len(str(p)) + 2 :])
    return Problem(paths[0], text)


def check_dataset(root: Path) -> list[Problem]:
    """Every inconsistency of the dataset ``root``, modifying nothing (one Problem per fault).

    Checks ``dataset.json``; every entry of ``episodes/``; every ``meta.json``; every
    loadable episode's ``signals.npz`` (size, SHA-256, columns, shapes, timestamps);
    episodes left ``recording`` by a dead recorder; and that ``index.json`` matches the
    folders. Live recordings, ``incomplete`` episodes and writers' temporary files (names
    starting with a dot) are not problems.
    """
    problems: list[Problem] = []
    episodes_dir = root / EPISODES_DIR
    try:
        check_dataset_json(root / DATASET_FILE)
    except DatasetError as exc:
        problems.append(_problem(exc, root / DATASET_FILE))
    if not episodes_dir.is_dir():
        return [*problems, Problem(episodes_dir, "missing")]
    with folder_lock(root / LOCK_FILE, exclusive=False):
        for entry in sorted(episodes_dir.iterdir()):
            if entry.name.startswith("."):
                continue  # a writer's temporary file or staging folder (open() cleans up)
            if not (is_episode_id(entry.name) and entry.is_dir()):
                problems.append(Problem(entry, "unexpected entry (not an episode folder)"))
        derived: list[dict[str, Any]] = []
        for folder in episode_folders(episodes_dir):
            try:
                info = read_info(folder)
            except DatasetError as exc:
                problems.append(_problem(exc, folder / META_FILE))
                continue
            derived.append(index_entry(info))
            if info.status == "recording" and not is_live(folder):
                problems.append(
                    Problem(folder / META_FILE, "left 'recording' by a recorder that is no "
                            "longer running (open the dataset to recover it)")
                )
            elif info.status in LOADABLE:
                try:
                    read_signals(folder, info)
                except DatasetError as exc:
                    problems.append(_problem(exc, folder / DATA_FILE, folder / META_FILE))
        problems.extend(_index_problems(root / INDEX_FILE, derived))
    return problems


def _index_problems(path: Path, derived: list[dict[str, Any]]) -> list[Problem]:
    """Where ``index.json`` at ``path`` disagrees with the entries the folders imply."""
    try:
        stored = read_index(path)
    except DatasetError as exc:
        return [_problem(exc, path)]
    problems = []
    by_id = {e["episode_id"]: e for e in stored}
    for entry in derived:
        eid = entry["episode_id"]
        old = by_id.pop(eid, None)
        if old is None:
            problems.append(Problem(path, f"episode {eid} is missing from the index"))
            continue
        for key in INDEX_FIELDS:
            if old.get(key) != entry[key]:
                problems.append(
                    Problem(path, f"episode {eid}: {key} is {old.get(key)!r}, "
                            f"its meta.json says {entry[key]!r}")
                )
    for eid in by_id:
        problems.append(
            Problem(path, f"lists episode {eid}, which has no valid episodes/{eid}/meta.json")
        )
    return problems
