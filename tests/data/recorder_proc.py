"""A recorder process for the crash tests: records fake episodes at full speed until killed.

Run as ``python recorder_proc.py DATASET PROGRESS [--rows N]``. PROGRESS is a file of three
int64 (memory-mapped, shared with the test): the id of the episode being recorded, the rows
appended to it so far, and the id of the last episode finished. Without ``--rows`` it records
forever; with ``--rows N`` it records one episode of N rows, flushes them to disk and exits
without finishing (a crash at a known point).
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np
from numpy.typing import NDArray

from telerehab.data import Dataset, EpisodeMeta

N_COLUMNS = 20
COLUMNS = ("tick", "time_s", "wall_time_s", *(f"signal_{j:02d}_m" for j in range(N_COLUMNS - 3)))
PERIOD_S = 1e-3
META = EpisodeMeta(
    participant=4,
    modality="rmkt",
    trial=1,
    control_period_s=PERIOD_S,
    seed=11,
    link_profile={"delay_s": 0.02, "loss": "none"},
    config={"fake": True},
)


def planned_rows(number: int) -> int:
    """Rows the forever mode gives episode ``number`` (1.5 to 7.5 s at 1 kHz)."""
    return 1500 + (number * 7919) % 6000


def expected_table(number: int, rows: int) -> NDArray[np.float64]:
    """The fake rows of episode ``number``, shape (rows, N_COLUMNS); column 1 is time_s."""
    i = np.arange(rows, dtype=np.float64)
    table = i[:, None] + 0.5 * np.arange(N_COLUMNS) + 1e4 * number
    table[:, 1] = i * PERIOD_S
    return table


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("dataset")
    parser.add_argument("progress")
    parser.add_argument("--rows", type=int, default=None)
    args = parser.parse_args()
    progress = np.memmap(args.progress, dtype=np.int64, mode="r+", shape=(3,))
    dataset = Dataset.create(args.dataset, exist_ok=True)
    print("ready", flush=True)
    while True:
        recorder = dataset.begin_episode(META, COLUMNS)
        number = int(recorder.episode_id)
        rows = planned_rows(number) if args.rows is None else args.rows
        table = expected_table(number, rows)  # ~0.1 ms: few kills land between begin and rows
        progress[1] = 0
        progress[0] = number
        for i in range(rows):
            recorder.append_row(table[i])  # type: ignore[arg-type]  # an ndarray row works too
            progress[1] = i + 1
        if args.rows is not None:
            recorder.flush()
            sys.stdout.flush()
            os._exit(0)  # no finish, no cleanup: like a crash
        recorder.finish()
        progress[2] = number


if __name__ == "__main__":
    sys.exit(main())
