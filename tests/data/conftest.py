from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from telerehab.data import Dataset, EpisodeInfo, EpisodeMeta
from telerehab.robot.columns import SLAVE_COLUMNS

PERIOD_S = 1e-3


def make_meta(participant: int = 3, modality: str = "tmkt", trial: int = 2) -> EpisodeMeta:
    return EpisodeMeta(
        participant=participant,
        modality=modality,  # type: ignore[arg-type]
        trial=trial,
        control_period_s=PERIOD_S,
        seed=42,
        link_profile={"delay_s": 0.05, "jitter_s": 0.005, "loss": "bernoulli", "loss_prob": 0.01},
        config={"controller": {"mode": "tmkt", "stiffness_n_m": [300.0, 300.0]}, "seed": 42},
    )


def slave_table(rng: np.random.Generator, rows: int) -> np.ndarray:
    """Random rows in SLAVE_COLUMNS order with true-looking tick, time and wall time."""
    table = rng.standard_normal((rows, len(SLAVE_COLUMNS)))
    table[:, 0] = np.arange(rows)
    table[:, 1] = np.arange(rows) * PERIOD_S
    table[:, 2] = 1.7e9 + np.cumsum(rng.uniform(0.9e-3, 1.1e-3, rows))
    table[::7, 13] = np.nan  # cmd_age_s before the first command: NaN is data, not an error
    return table


def record(dataset: Dataset, table: np.ndarray, meta: EpisodeMeta | None = None) -> EpisodeInfo:
    with dataset.begin_episode(meta or make_meta(), SLAVE_COLUMNS) as recorder:
        for row in table.tolist():
            recorder.append_row(row)
    return recorder.info


@pytest.fixture
def dataset(tmp_path: Path) -> Dataset:
    return Dataset.create(tmp_path / "ds")


@pytest.fixture
def filled(dataset: Dataset, rng: np.random.Generator) -> tuple[Dataset, list[np.ndarray]]:
    """A dataset with three complete episodes (1234, 300 and 2 rows)."""
    tables = [slave_table(rng, n) for n in (1234, 300, 2)]
    for k, table in enumerate(tables):
        record(dataset, table, make_meta(participant=k, modality=("tmkt", "rmkt")[k % 2]))
    return dataset, tables
