"""The text of the ``telerehab data`` subcommands (ls, show, check, export), as lines to print."""

from __future__ import annotations

import json
import shutil
from collections import Counter
from pathlib import Path

import numpy as np

from telerehab.data.dataset import Dataset
from telerehab.data.episode import META_FILE
from telerehab.data.export import export_csv
from telerehab.data.meta import LOADABLE, info_to_json
from telerehab.errors import DatasetError


def ls_lines(dataset: Dataset) -> tuple[list[str], bool]:
    """One line per episode: id, participant, modality, trial, status, rows, duration.

    Returns:
        ``(lines, ok)``; ``ok`` is False if some ``meta.json`` could not be read (its line says
        why).
    """
    lines = [f"{'id':<8} {'participant':>11} {'modality':<8} {'trial':>5} {'status':<10} "
             f"{'rows':>9} {'duration_s':>10}"]
    ok = True
    for eid in dataset.episode_ids():
        try:
            info = dataset.info(eid)
        except DatasetError as exc:
            lines.append(f"{eid:<8} error: {exc}")
            ok = False
            continue
        m = info.meta
        lines.append(f"{eid:<8} {m.participant:>11} {m.modality:<8} {m.trial:>5} "
                     f"{info.status:<10} {info.rows:>9} {info.duration_s:>10.3f}")
    return lines, ok


def _fmt(x: float) -> str:
    return f"{x:.6g}"


def show_lines(dataset: Dataset, episode_id: str) -> list[str]:
    """An episode's metadata (without the columns) and per-column unit, min, mean, max.

    Raises:
        DatasetError: no such episode, or its files are invalid.
    """
    info = dataset.info(episode_id)
    obj = info_to_json(info)
    del obj["columns"]
    lines = [f"episode {info.episode_id} ({info.status}) in {dataset.root}",
             *json.dumps(obj, indent=2, sort_keys=True).splitlines()]
    if info.status not in LOADABLE:
        return [*lines, f"no data to load ({info.status})"]
    episode = dataset.load(episode_id)
    width = max(len(c) for c in info.columns)
    lines.append(f"{'column':<{width}} {'unit':<6} {'min':>12} {'mean':>12} {'max':>12} "
                 f"{'non-finite':>10}")
    for name, unit in zip(info.columns, info.units, strict=True):
        col = episode.signals[name]
        finite = col[np.isfinite(col)]
        lo, mean, hi = ((_fmt(finite.min()), _fmt(finite.mean()), _fmt(finite.max()))
                        if finite.size else ("nan", "nan", "nan"))
        lines.append(f"{name:<{width}} {unit:<6} {lo:>12} {mean:>12} {hi:>12} "
                     f"{col.size - finite.size:>10}")
    return lines


def check_lines(dataset: Dataset) -> tuple[list[str], bool]:
    """One line per problem naming the file, or a one-line summary if there is none.

    Returns:
        ``(lines, ok)``.
    """
    problems = dataset.check()
    if problems:
        return [str(p) for p in problems], False
    counts = Counter(info.status for info in dataset.episodes())
    summary = ", ".join(f"{n} {status}" for status, n in sorted(counts.items())) or "empty"
    return [f"{dataset.root}: ok ({sum(counts.values())} episodes: {summary})"], True


def export_lines(dataset: Dataset, episode_id: str | None, out: Path) -> list[str]:
    """Export one episode to the CSV file ``out``, or every loadable one into the folder ``out``.

    A folder export writes ``<id>.csv`` and a copy of its ``meta.json`` as ``<id>.meta.json``
    per ``complete`` or ``recovered`` episode and skips the others.

    Raises:
        DatasetError: no such episode, it has no data, its files are invalid, or ``out`` cannot
            be written.
    """
    try:
        if episode_id is not None:
            episode = dataset.load(episode_id)
            export_csv(episode, out)
            return [f"{out}: {episode.rows} rows × {len(episode.info.columns)} columns"]
        out.mkdir(parents=True, exist_ok=True)
        lines = []
        for info in dataset.episodes():
            if info.status not in LOADABLE:
                lines.append(f"skipped episode {info.episode_id} ({info.status})")
                continue
            export_csv(dataset.load(info.episode_id), out / f"{info.episode_id}.csv")
            shutil.copyfile(dataset.episode_dir(info.episode_id) / META_FILE,
                            out / f"{info.episode_id}.meta.json")
            lines.append(f"{out / info.episode_id}.csv: {info.rows} rows")
        return lines
    except OSError as exc:
        raise DatasetError(f"{out}: cannot export: {exc}") from exc
