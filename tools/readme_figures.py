"""Regenerate the README's figures from the commands that give them, so none goes stale.

    python tools/readme_figures.py --check          # exit 1 and list every figure that differs
    python tools/readme_figures.py --write          # rewrite them in README.md
    python tools/readme_figures.py --only modality  # one source

A figure in the README is written between markers naming its source and the value's path in
that source's JSON, with a format:

    TMKT/RMKT <!-- fig modality-seeds effect.ratio_mean .2f -->2.31<!-- /fig -->

Each source (:data:`SOURCES`) is one command with its seed; the README names the same command
beside its figures. Every source is run once per call, into ``--out`` (default a temporary
folder), and its ``report.json`` (or the last JSON line it prints) is read. A path is dotted
keys and list indexes (``rows.0.stable``); ``len`` after a path counts a list's items.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
MARKER = re.compile(
    r"<!-- fig (?P<source>[a-z0-9-]+) (?P<path>[A-Za-z0-9_.\-]+)(?: (?P<fmt>[^ ]+))? -->"
    r"(?P<value>.*?)<!-- /fig -->"
)


@dataclass(frozen=True)
class Source:
    """One command whose output the README quotes."""

    argv: tuple[str, ...]
    """``telerehab`` arguments; ``{out}`` is replaced by the source's run folder."""
    json_from: str = "report"
    """``report``: ``{out}/report.json``; ``stdout``: the last line printed."""


SOURCES: dict[str, Source] = {
    "modality": Source(("experiment", "modality", "--participants", "4", "--trials", "5",
                        "--seed", "0", "--out", "{out}")),
    "modality-seeds": Source(("experiment", "modality", "--seeds", "0-9", "--out", "{out}")),
    "delay-sweep": Source(("experiment", "delay-sweep", "--seed", "0", "--out", "{out}")),
    "assist": Source(("experiment", "assist", "--seed", "0", "--out", "{out}")),
    "bench-gmr": Source(("bench", "gmr", "--json"), json_from="stdout"),
}


def lookup(data: Any, path: str) -> Any:
    """The value at a dotted ``path`` of ``data`` (keys, list indexes, a final ``len``)."""
    value = data
    for part in path.split("."):
        if part == "len":
            value = len(value)
        elif isinstance(value, list):
            value = value[int(part)]
        else:
            value = value[part]
    return value


def formatted(value: Any, fmt: str | None) -> str:
    """``value`` as the README shows it (``fmt`` a format spec; none: ``str``)."""
    if fmt is None:
        return str(value)
    return format(value, fmt)


def rewrite(text: str, results: dict[str, Any]) -> tuple[str, list[str]]:
    """``text`` with every marked figure of a source in ``results`` regenerated.

    Returns:
        The new text and one line per figure that changed (``source path: old -> new``).
    """
    changed: list[str] = []

    def replace(match: re.Match[str]) -> str:
        source = match["source"]
        if source not in results:
            return match[0]
        new = formatted(lookup(results[source], match["path"]), match["fmt"])
        if new != match["value"]:
            changed.append(f"{source} {match['path']}: {match['value']} -> {new}")
        head = match[0][: match.start("value") - match.start()]
        return f"{head}{new}<!-- /fig -->"

    return MARKER.sub(replace, text), changed


def run_source(name: str, out: Path, telerehab: str) -> Any:
    """Run one source's command and return its JSON."""
    source = SOURCES[name]
    run_dir = out / name
    argv = [telerehab, *(a.replace("{out}", str(run_dir)) for a in source.argv)]
    print(f"running {' '.join(argv[1:])}", flush=True)
    proc = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise SystemExit(f"readme_figures: {' '.join(argv)} exited {proc.returncode}:\n"
                         f"{proc.stderr[-2000:]}")
    if source.json_from == "stdout":
        return json.loads(proc.stdout.strip().splitlines()[-1])
    return json.loads((run_dir / "report.json").read_text())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    mode = parser.add_mutually_exclusive_group(required=True)
    mode.add_argument("--check", action="store_true", help="exit 1 if a figure is stale")
    mode.add_argument("--write", action="store_true", help="rewrite README.md")
    parser.add_argument("--only", action="append", choices=sorted(SOURCES), default=None)
    parser.add_argument("--out", default=None, help="folder for the runs (default: temporary)")
    parser.add_argument("--telerehab", default=str(Path(sys.executable).parent / "telerehab"))
    args = parser.parse_args(argv)
    text = README.read_text()
    used = sorted({m["source"] for m in MARKER.finditer(text)})
    unknown = sorted(set(used) - set(SOURCES))
    if unknown:
        raise SystemExit(f"readme_figures: README names unknown sources {unknown}")
    names = [n for n in used if args.only is None or n in args.only]
    with tempfile.TemporaryDirectory(prefix="readme-figures-") as tmp:
        out = Path(args.out) if args.out else Path(tmp)
        results = {name: run_source(name, out, args.telerehab) for name in names}
    new_text, changed = rewrite(text, results)
    for line in changed:
        print(line)
    print(f"{len(changed)} of {len(MARKER.findall(text))} figures changed "
          f"(sources run: {', '.join(names) or 'none'})")
    if args.write:
        README.write_text(new_text)
        return 0
    return 1 if changed else 0


if __name__ == "__main__":
    sys.exit(main())
