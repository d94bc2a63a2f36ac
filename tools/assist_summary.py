"""Seed 002 ablation over several seeds: mean [min, max] per population and method.

Usage::

    for s in 0 1 2 3 4; do telerehab experiment assist --seed $s --out runs/assist-$s; done
    python tools/assist_summary.py runs/assist-{0..4}

Prints one Markdown table per therapist population (the README's seed 002 figures).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

from telerehab.experiments.assist import summarise

_COLUMNS = (
    ("mae_n", "net MAE [N]", 2),
    ("ae_max_n", "net AE_max [N]", 1),
    ("rho", "net ρ", 2),
    ("rho_helping", "net ρ helping", 2),
    ("vs_therapist.mae_n", "f_T vs therapist MAE [N]", 2),
    ("vs_therapist.ae_max_n", "AE_max [N]", 1),
    ("vs_therapist.rho", "ρ", 2),
    ("vs_therapist.rho_helping", "ρ helping", 2),
    ("goal_shortfall_mm", "shortfall [mm]", 1),
)


def _cell(stat: dict[str, float] | None, digits: int) -> str:
    if stat is None:
        return "–"
    return f"{stat['mean']:.{digits}f} [{stat['min']:.{digits}f}, {stat['max']:.{digits}f}]"


def main(argv: list[str]) -> int:
    """Read ``<dir>/report.json`` for every directory given; print the tables."""
    if not argv:
        print(__doc__)
        return 2
    reports: list[dict[str, Any]] = [
        json.loads((Path(d) / "report.json").read_text()) for d in argv
    ]
    seeds = ", ".join(str(r["seed"]) for r in reports)
    for pop, methods in summarise(reports).items():
        print(f"\n{pop} (seeds {seeds}; mean [min, max] over seeds)\n")
        print("| method | " + " | ".join(c[1] for c in _COLUMNS) + " | reached |")
        print("|---" * (len(_COLUMNS) + 2) + "|")
        for method, entry in methods.items():
            cells = [_cell(entry[key], digits) for key, _, digits in _COLUMNS]
            print(f"| {method} | " + " | ".join(cells) + f" | {entry['reached']} |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
