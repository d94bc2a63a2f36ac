"""Recorded demonstrations: a crash-safe dataset of episodes in an open, documented format.

## Dataset format (`telerehab.dataset`, version 1)

A dataset is a folder; each trial is an *episode*: every signal at the control rate (one row
per tick) with true timestamps, what was commanded after the safety limits, and the metadata
(participant, modality, trial, link profile, seed, config, software version). Every file is
strict JSON (UTF-8, no NaN/Infinity) or numpy float64 data, so numpy, pandas, MATLAB or Julia
read it without telerehab.

```text
my-dataset/
├── dataset.json        {"format": "telerehab.dataset", "format_version": 1,
│                        "created_wall_time_s": …, "software_version": …}
├── index.json          one summary per episode, derived from episodes/*/meta.json
├── dataset.lock        empty; writers take an advisory flock on it (ignore it)
└── episodes/
    ├── 000001/         status "complete" (or "recovered")
    │   ├── meta.json   metadata, column names and units, status, row count, checksum
    │   └── signals.npz one float64 array of shape (rows,) per column
    └── 000002/         status "recording": a recorder is writing it
        ├── meta.json
        └── signals.f64 raw rows so far (header-less float64, see below)
```

Episode ids are six (or more) digits, allocated in increasing order. Names starting with a dot
(`.…tmp` files, `.000003.staging/` folders) are a writer's temporary files: ignore them.

**`signals.npz`** — a plain uncompressed `.npz` (what `numpy.savez` writes): one member per
column, named after it, each a little-endian float64 array of shape `(rows,)`. The column named
by `meta.json["time_column"]` (`time_s`, sim time [s]) is finite and strictly increasing.
Units are in the column names (`_s`, `_m`, `_m_s`, `_n`, …) and in `meta.json["columns"]`;
flags and counters (`tick`, `hold`, `accepted`, …) have unit `"1"`. For teleoperation the
columns are a side's signal table, e.g. the slave's `tick, time_s, wall_time_s, s_m, …,
cmd_position_m, cmd_velocity_m_s, …` where the `cmd_*` columns hold the command as applied,
after the safety limits, and `wall_time_s` the measured wall-clock time [s since the epoch].

**`signals.f64`** — while recording: rows appended in chunks, each row the columns in
`meta.json["columns"]` order as little-endian IEEE-754 float64 (`<f8`), row-major, no header.
A file cut at any byte is readable up to its last whole row. Finished and recovered episodes
no longer have it; `incomplete` ones may keep it for inspection.

**`meta.json`** — one object:

| field | type | meaning |
|---|---|---|
| `format`, `format_version` | str, int | `"telerehab.episode"`, `1` |
| `episode_id` | str | its folder's name |
| `status` | str | `recording`, `complete`, `recovered` or `incomplete` |
| `reason` | str | why it was recovered or is incomplete (`""` otherwise) |
| `participant`, `trial` | int | participant and trial numbers (>= 0) |
| `modality` | str | `rmkt` (robot-mediated, by hand) or `tmkt` (telerobot-mediated) |
| `seed` | int | the session's RNG seed |
| `link_profile` | object | the link's delay / jitter / loss profile |
| `config` | object | the run's full configuration |
| `software_version` | str | version of telerehab that recorded it |
| `control_period_s` | float | control (row) period [s]; 0.001 at 1 kHz |
| `columns` | list | `{"name": …, "unit": …}` per column, in storage order |
| `time_column` | str | the sim-time column [s] |
| `rows` | int | rows in `signals.npz` |
| `start_wall_time_s` | float | wall-clock start [s since the epoch] |
| `end_wall_time_s` | float | wall-clock end [s since the epoch]; null while recording |
| `first_time_s`, `last_time_s` | float | first and last time-column values (null if no data) |
| `data_file` | str | `"signals.npz"` when there is data to load, else null |
| `data_bytes`, `sha256` | int, str | size [bytes], SHA-256 (hex) of `signals.npz`; or null |

**Status.** `complete`: finished normally. `recovered`: the recorder died (killed, crashed,
power cut); its rows up to the first invalid timestamp were kept, at most ~0.75 s before the
last row it appended (1 s guaranteed). `incomplete`: aborted (the recording raised, or was
aborted) or nothing usable survived; it has no `signals.npz`. Only `complete` and `recovered`
episodes have data to load.

**`index.json`** — `{"format": "telerehab.dataset.index", "format_version": 1,
"episodes": [...]}`, one entry per episode in id order with `episode_id`, `status`,
`participant`, `modality`, `trial`, `rows`, `duration_s` (`last_time_s - first_time_s`),
`start_wall_time_s` and `sha256`, copied from the `meta.json` files. It is a convenience: the
episode folders are the truth, and `telerehab data check` verifies that the two agree.

**Crash safety.** Every JSON and `.npz` file is replaced atomically (temporary file, fsync,
rename, fsync of the folder), so a file is always either its old or its new version. A
recorder killed at any instant (even `kill -9`) never touches earlier episodes; opening the
dataset afterwards (`Dataset.open`, or any `telerehab data` command except a plain `check`)
turns its episode into `recovered` or `incomplete`, removes the dead writer's temporary files
and brings `index.json` up to date. Several recorders (processes) may write episodes into one
dataset at once; a live recording is never mistaken for a dead one (the recorder holds a
`flock` on its `signals.f64`, which the kernel releases when the process dies). POSIX, local
filesystems.

### Reading a dataset with plain numpy

```python
import hashlib, json
from pathlib import Path
import numpy as np

root = Path("my-dataset")
for entry in json.loads((root / "index.json").read_text())["episodes"]:
    if entry["status"] not in ("complete", "recovered"):
        continue
    folder = root / "episodes" / entry["episode_id"]
    meta = json.loads((folder / "meta.json").read_text())
    data = (folder / "signals.npz").read_bytes()
    assert hashlib.sha256(data).hexdigest() == meta["sha256"]  # optional integrity check
    with np.load(folder / "signals.npz") as signals:
        t_s, force_n = signals["time_s"], signals["force_n"]
    print(meta["participant"], meta["modality"], meta["trial"], t_s.shape, force_n.max())
```

With pandas: `pandas.DataFrame(dict(np.load(folder / "signals.npz")))`, columns ordered as
`[c["name"] for c in meta["columns"]]`. A raw file (an episode being recorded):

```python
names = [c["name"] for c in meta["columns"]]
flat = np.fromfile(folder / "signals.f64", dtype="<f8")
rows = flat[: flat.size // len(names) * len(names)].reshape(-1, len(names))
```

### Command line

```text
telerehab data ls DATASET                   one line per episode
telerehab data show DATASET EPISODE         metadata and per-column min / mean / max
telerehab data check DATASET [--repair]     exit 0 if consistent, else 2 and one line per problem
telerehab data export DATASET EPISODE --csv OUT.csv
telerehab data export DATASET --csv OUT_DIR       every loadable episode: <id>.csv, <id>.meta.json
telerehab data bench [--rows N] [--paced]   time append_row and the chunk flushes
```

CSV files have a header of column names and values printed with 17 significant digits
(bit-exact when read back).
"""

from telerehab.data.dataset import Dataset, Problem
from telerehab.data.episode import Episode
from telerehab.data.export import export_csv
from telerehab.data.meta import (
    MODALITIES,
    STATUSES,
    EpisodeInfo,
    EpisodeMeta,
    EpisodeStatus,
    Modality,
    unit_of,
)
from telerehab.data.recorder import EpisodeRecorder, RecorderStats

__all__ = [
    "MODALITIES",
    "STATUSES",
    "Dataset",
    "Episode",
    "EpisodeInfo",
    "EpisodeMeta",
    "EpisodeRecorder",
    "EpisodeStatus",
    "Modality",
    "Problem",
    "RecorderStats",
    "export_csv",
    "unit_of",
]
