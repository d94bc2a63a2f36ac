"""What a fault did to the dataset: finished episodes lost, changed, unloadable or wrong.

Part of a fault's verdict (episodes lost must be 0); kept apart from the signal analysis in
:mod:`telerehab.experiments.faults.verdict` because it reads the dataset on disk.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from telerehab.data import Dataset
from telerehab.errors import DatasetError
from telerehab.experiments.faults.live import SideRun
from telerehab.robot.columns import SLAVE_COLUMNS


@dataclass
class DataOutcome:
    """What happened to the dataset."""

    episodes: list[dict[str, Any]]
    lost: int
    problems: list[str]
    verified: int
    interrupted: dict[str, Any] | None = None


def check_dataset(root: Path, before: dict[str, str], clean: Sequence[SideRun]) -> DataOutcome:
    """Every finished episode still there, unchanged, loadable and equal to the slave's signals.

    Args:
        root: the session's dataset.
        before: finished episodes (id → SHA-256) just before the fault.
        clean: the slave processes that stopped cleanly (their signals and recorded ids).
    """
    problems = [str(p) for p in Dataset.open(root, recover=False).check()]
    dataset = Dataset.open(root)
    infos = {info.episode_id: info for info in dataset.episodes()}
    lost = 0
    bad: set[str] = set()
    for eid, sha in before.items():
        info = infos.get(eid)
        if info is None or info.sha256 != sha:
            problems.append(f"episode {eid}: missing or changed since before the fault")
            bad.add(eid)
    loaded = {}
    for eid, info in infos.items():
        if info.status not in ("complete", "recovered"):
            continue
        try:
            loaded[eid] = dataset.load(eid)
        except DatasetError as exc:
            problems.append(str(exc))
            bad.add(eid)
    verified = 0
    for run in clean:
        if run.signals is None or run.stats is None:
            continue
        for eid in run.stats.get("recorded_episodes", []):
            episode = loaded.get(eid)
            if episode is None:
                problems.append(f"episode {eid} recorded by {run.label} cannot be loaded")
                bad.add(eid)
                continue
            ticks = episode.column("tick").astype(np.int64)
            same = all(
                np.array_equal(episode.column(c), run.signals[c][ticks], equal_nan=True)
                for c in SLAVE_COLUMNS
            )
            if same:
                verified += 1
            else:
                problems.append(f"episode {eid} differs from {run.label}'s own signals")
                bad.add(eid)
    lost = len(bad)
    episodes = [
        {"episode_id": eid, "status": info.status, "rows": info.rows,
         "duration_s": round(info.duration_s, 3), "trial": info.meta.trial}
        for eid, info in infos.items()
    ]
    return DataOutcome(episodes, lost, problems, verified)
