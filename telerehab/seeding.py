"""Named random streams of a session: each depends only on the seed, its name and its numbers."""

from __future__ import annotations

from typing import Final, Literal

import numpy as np

Stream = Literal["participant", "trial", "motor_noise", "reference", "cmd_link", "fb_link"]
_STREAM_IDS: Final[dict[Stream, int]] = {
    "participant": 1,
    "reference": 2,
    "trial": 3,
    "motor_noise": 4,
    "cmd_link": 101,
    "fb_link": 102,
}


def stream_rng(seed: int, stream: Stream, *extra: int) -> np.random.Generator:
    """The generator of one named random stream of a session.

    Each stream depends only on the seed, its name and ``extra`` (e.g. participant and trial
    numbers), so a side in another process draws exactly what it would draw in this one.

    Args:
        seed: the session seed (>= 0).
        stream: which stream.
        *extra: further non-negative integers that select a sub-stream.

    Returns:
        A fresh generator.
    """
    return np.random.default_rng([seed, _STREAM_IDS[stream], *extra])
