"""The dataset folder's layout: its file names, its JSON files and the derived ``index.json``.

The episode folders are the truth and ``index.json`` is derived from them, so everything that
reads or rewrites the index from the folders lives here, shared by the dataset, its check and
its recovery. The format itself: ``docs/data.md``.
"""

from __future__ import annotations

import json
import logging
import os
from pathlib import Path
from typing import Any, Final

from telerehab.data._fs import atomic_write_json, try_lock_exclusive
from telerehab.data.episode import META_FILE, RAW_FILE
from telerehab.data.meta import EpisodeInfo, info_from_json, is_episode_id
from telerehab.errors import DatasetError

log = logging.getLogger(__name__)

DATASET_FILE: Final = "dataset.json"
INDEX_FILE: Final = "index.json"
LOCK_FILE: Final = "dataset.lock"
EPISODES_DIR: Final = "episodes"
STAGING_SUFFIX: Final = ".staging"
DATASET_FORMAT: Final = "telerehab.dataset"
INDEX_FORMAT: Final = "telerehab.dataset.index"
FORMAT_VERSION: Final = 1
INDEX_FIELDS: Final = (
    "episode_id",
    "status",
    "participant",
    "modality",
    "trial",
    "rows",
    "duration_s",
    "start_wall_time_s",
    "sha256",
)


def index_entry(info: EpisodeInfo) -> dict[str, Any]:
    """The summary of one episode that ``index.json`` lists (keys :data:`INDEX_FIELDS`)."""
    return {
        "episode_id": info.episode_id,
        "status": info.status,
        "participant": info.meta.participant,
        "modality": info.meta.modality,
        "trial": info.meta.trial,
        "rows": info.rows,
        "duration_s": info.duration_s,
        "start_wall_time_s": info.start_wall_time_s,
        "sha256": info.sha256,
    }


def read_json(path: Path) -> Any:
    """The JSON value in ``path``.

    Raises:
        DatasetError: missing, unreadable or not valid JSON (the message names the file).
    """
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise DatasetError(f"{path}: missing") from None
    except (OSError, UnicodeError) as exc:
        raise DatasetError(f"{path}: cannot read: {exc}") from exc
    try:
        return json.loads(text)
    except ValueError as exc:
        raise DatasetError(f"{path}: not valid JSON ({exc})") from exc


def read_info(folder: Path) -> EpisodeInfo:
    """Read and validate ``<folder>/meta.json``.

    Raises:
        DatasetError: missing, not JSON, invalid, or naming another episode than its folder.
    """
    path = folder / META_FILE
    info = info_from_json(read_json(path), path)
    if info.episode_id != folder.name:
        raise DatasetError(
            f"{path}: episode_id {info.episode_id!r} does not match its folder {folder.name!r}"
        )
    return info


def is_live(folder: Path) -> bool:
    """Whether a recorder holds the ``flock`` on ``<folder>/signals.f64``."""
    try:
        fd = os.open(folder / RAW_FILE, os.O_RDONLY)
    except FileNotFoundError:
        return False
    try:
        return not try_lock_exclusive(fd)
    finally:
        os.close(fd)


def episode_folders(episodes_dir: Path) -> list[Path]:
    """The episode folders in ``episodes_dir``, in id order."""
    folders = [p for p in episodes_dir.iterdir() if is_episode_id(p.name) and p.is_dir()]
    return sorted(folders, key=lambda p: int(p.name))


def derived_index(episodes_dir: Path) -> list[dict[str, Any]]:
    """The index entries the episode folders imply (invalid ``meta.json`` left out, logged)."""
    entries = []
    for folder in episode_folders(episodes_dir):
        try:
            entries.append(index_entry(read_info(folder)))
        except DatasetError as exc:  # reported by check(); the index lists valid episodes
            log.warning("index leaves out %s: %s", folder.name, exc)
    return entries


def write_index(root: Path) -> list[dict[str, Any]]:
    """Rewrite ``<root>/index.json`` from the episode folders (dataset lock held); the entries."""
    entries = derived_index(root / EPISODES_DIR)
    atomic_write_json(root / INDEX_FILE, index_json(entries))
    return entries


def index_json(entries: list[dict[str, Any]]) -> dict[str, Any]:
    """The ``index.json`` object listing ``entries``."""
    return {"format": INDEX_FORMAT, "format_version": FORMAT_VERSION, "episodes": entries}


def read_index(path: Path) -> list[dict[str, Any]]:
    """The entries of ``index.json``.

    Raises:
        DatasetError: missing, not JSON, wrong format or version, malformed entries.
    """
    obj = read_json(path)
    if not isinstance(obj, dict) or obj.get("format") != INDEX_FORMAT:
        raise DatasetError(f"{path}: not a {INDEX_FORMAT} file (field 'format')")
    if obj.get("format_version") != FORMAT_VERSION:
        raise DatasetError(
            f"{path}: format_version {obj.get('format_version')!r} is not supported "
            f"(supported: {FORMAT_VERSION})"
        )
    entries = obj.get("episodes")
    if not isinstance(entries, list) or not all(
        isinstance(e, dict) and isinstance(e.get("episode_id"), str) for e in entries
    ):
        raise DatasetError(f"{path}: field 'episodes' must be a list of objects with episode_id")
    result: list[dict[str, Any]] = entries
    return result


def check_dataset_json(path: Path) -> None:
    """Check that ``path`` is a ``dataset.json`` of a supported version.

    Raises:
        DatasetError: missing, not JSON, another format or an unsupported version.
    """
    if not path.exists():
        raise DatasetError(f"{path}: missing, so {path.parent} is not a telerehab dataset")
    obj = read_json(path)
    if not isinstance(obj, dict) or obj.get("format") != DATASET_FORMAT:
        raise DatasetError(f"{path}: not a {DATASET_FORMAT} file (field 'format')")
    if obj.get("format_version") != FORMAT_VERSION:
        raise DatasetError(
            f"{path}: format_version {obj.get('format_version')!r} is not supported "
            f"(supported: {FORMAT_VERSION})"
        )

