"""Writing an experiment's ``report.json``: strict JSON (no NaN), numpy scalars made plain."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np


def json_ready(value: Any) -> Any:
    """``value`` with non-finite floats as None and numpy scalars as Python ones, recursively."""
    if isinstance(value, dict):
        return {k: json_ready(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_ready(v) for v in value]
    if isinstance(value, np.floating):
        value = float(value)
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_report(folder: Path, report: dict[str, Any], markdown: str) -> dict[str, Any]:
    """Write ``report.json`` (sorted keys, so a seed repeats it byte for byte) and ``report.md``.

    Returns:
        The report as written (:func:`json_ready` applied).
    """
    clean: dict[str, Any] = json_ready(report)
    (folder / "report.json").write_text(
        json.dumps(clean, indent=2, sort_keys=True, allow_nan=False) + "\n"
    )
    (folder / "report.md").write_text(markdown)
    return clean
