"""Recorded demonstrations: a crash-safe dataset of episodes in an open, documented format.

A :class:`Dataset` is a folder of episodes (one per trial): every signal at the control rate
with true timestamps, the commands as applied after the safety limits, and the metadata, all in
strict JSON or numpy float64 so tools other than telerehab read it. The format
(``telerehab.dataset`` v1, every field of ``meta.json``), reading it with plain numpy, the
command line and the design of its crash safety: ``docs/data.md``.
"""

from telerehab.data.check import Problem
from telerehab.data.dataset import Dataset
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
