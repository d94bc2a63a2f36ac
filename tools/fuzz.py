"""Fuzz the message decoder, the config loaders, the model loader and the dataset reader.

Runs each target of ``tests/fuzz/targets.py`` for ``--examples`` generated inputs (100,000 by
default) and prints per target the inputs run, the time and every distinct failure: an
exception other than the project's ``TelerehabError`` (or a broken invariant, as
AssertionError), where it was raised and the shortest input that raised it.

Inputs come from the targets' hypothesis strategies, generation only (no shrinking: a failure
is recorded, not stopped at). Where a target can derive cheap variants of an input (more
random byte or value mutations), each hypothesis example is followed by ``--derived`` of them,
so hypothesis's own cost (milliseconds per example, far more than a decode) is shared; both
kinds are counted as inputs. Each target's inputs are split into chunks with their own seeds,
spread over ``--jobs`` processes. Exit status 1 if any target failed.

    .venv/bin/python tools/fuzz.py [--examples N] [--targets codec,config,model,dataset]
                                   [--seed S] [--jobs J] [--chunks C] [--derived K]
"""

from __future__ import annotations

import argparse
import logging
import multiprocessing
import os
import random
import sys
import tempfile
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
MAX_INPUT_REPR = 300
"""Characters of an input shown in a failure."""


@dataclass
class Failure:
    """One distinct failure: an exception type raised at one place."""

    kind: str
    where: str
    message: str
    shortest_input: str
    count: int = 0


@dataclass
class Report:
    """What one target's run (or one chunk of it) found."""

    name: str
    inputs: int = 0
    derived: int = 0
    seconds: float = 0.0
    failures: dict[tuple[str, str], Failure] = field(default_factory=dict)

    def merge(self, other: Report) -> None:
        """Add a chunk's counts and failures to this report."""
        self.inputs += other.inputs
        self.derived += other.derived
        self.seconds += other.seconds
        for key, failure in other.failures.items():
            mine = self.failures.get(key)
            if mine is None:
                self.failures[key] = failure
                continue
            mine.count += failure.count
            if _better(failure.shortest_input, mine.shortest_input):
                mine.shortest_input = failure.shortest_input


def _safe_repr(value: object) -> str:
    try:
        return repr(value)
    except ValueError as exc:  # an int of more than sys.get_int_max_str_digits() digits
        return f"<unprintable input: {exc}>"


def _better(a: str, b: str) -> bool:
    """Whether input text ``a`` is a better example than ``b`` (printable, then shorter)."""
    return (a.startswith("<unprintable"), len(a)) < (b.startswith("<unprintable"), len(b))


def _where(exc: BaseException) -> str:
    """The innermost frame in the product (telerehab/), else the innermost frame."""
    frames = traceback.extract_tb(exc.__traceback__)
    ours = [f for f in frames if "/telerehab/" in f.filename] or frames
    frame = ours[-1]
    name = frame.filename
    if name.startswith(str(REPO)):
        name = str(Path(name).relative_to(REPO))
    return f"{name}:{frame.lineno} ({frame.name})"


def fuzz_chunk(task: tuple[str, int, int, int, str | None]) -> Report:
    """Run ``examples`` inputs of one target with one seed; record, never raise, failures."""
    name, examples, seed, derived, scratch_base = task
    sys.path.insert(0, str(REPO / "tests"))
    logging.disable(logging.CRITICAL)  # the dataset's recovery warns on every repaired copy
    from fuzz.targets import TARGETS
    from hypothesis import HealthCheck, Phase, given, settings
    from hypothesis import seed as hypothesis_seed

    target = next(t for t in TARGETS if t.name == name)
    report = Report(name)
    per_example = 1 + (derived if target.derive is not None else 0)
    rng = random.Random(seed)
    with tempfile.TemporaryDirectory(prefix=f"fuzz-{name}-", dir=scratch_base) as folder:
        scratch = Path(folder)
        if target.prepare is not None:
            target.prepare(scratch)

        def feed(value: Any) -> None:
            report.inputs += 1
            try:
                target.run(value, scratch)
            except Exception as exc:  # the harness records every escape: that is the finding
                key = (type(exc).__name__, _where(exc))
                shown = _safe_repr(value)
                failure = report.failures.get(key)
                if failure is None:
                    failure = Failure(key[0], key[1], str(exc)[:200], shown)
                    report.failures[key] = failure
                elif _better(shown, failure.shortest_input):
                    failure.shortest_input = shown
                failure.count += 1

        @settings(max_examples=-(-examples // per_example), deadline=None, database=None,
                  phases=[Phase.generate], suppress_health_check=list(HealthCheck))
        @hypothesis_seed(seed)
        @given(target.inputs)
        def run(value: Any) -> None:
            feed(value)
            for _ in range(per_example - 1):
                if report.inputs >= examples:
                    return
                assert target.derive is not None
                report.derived += 1
                feed(target.derive(value, rng))

        start = time.perf_counter()
        run()
        report.seconds = time.perf_counter() - start
    return report


def _print(report: Report, examples: int) -> bool:
    rate = report.inputs / report.seconds if report.seconds else 0.0
    crashes = sum(f.count for f in report.failures.values())
    made = f"{report.inputs - report.derived} hypothesis + {report.derived} derived"
    print(f"{report.name:8s} {report.inputs:7d} inputs ({made}) in {report.seconds:7.1f} s "
          f"({rate:5.0f}/s): {crashes} failing input(s), "
          f"{len(report.failures)} distinct failure(s)", flush=True)
    if report.inputs < examples:
        print(f"  note: hypothesis stopped after {report.inputs} of {examples} inputs")
    for failure in report.failures.values():
        shown = failure.shortest_input
        if len(shown) > MAX_INPUT_REPR:
            shown = shown[:MAX_INPUT_REPR] + "…"
        print(f"  {failure.kind} at {failure.where}, {failure.count}x: {failure.message}")
        print(f"    shortest input: {shown}", flush=True)
    return bool(report.failures)


def main() -> int:
    names = ("codec", "config", "model", "dataset")
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--examples", type=int, default=100_000, help="inputs per target")
    parser.add_argument("--targets", default=",".join(names),
                        help=f"comma-separated subset of: {', '.join(names)}")
    parser.add_argument("--seed", type=int, default=0, help="first hypothesis seed")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="processes")
    parser.add_argument("--chunks", type=int, default=8,
                        help="chunks (seeds) per target, spread over the processes")
    parser.add_argument("--derived", type=int, default=9,
                        help="derived variants fed after each hypothesis example (0: none)")
    parser.add_argument("--scratch", default=None,
                        help="folder for the files the targets write (default: a temporary "
                             "folder, in /dev/shm when there is one)")
    args = parser.parse_args()
    wanted = [n for n in args.targets.split(",") if n]
    unknown = sorted(set(wanted) - set(names))
    if unknown:
        parser.error(f"unknown target(s) {', '.join(unknown)}")
    base = args.scratch or ("/dev/shm" if Path("/dev/shm").is_dir() else None)
    chunks = max(1, min(args.chunks, args.examples))
    tasks = []
    for name in wanted:
        sizes = [args.examples // chunks + (i < args.examples % chunks) for i in range(chunks)]
        tasks += [(name, n, args.seed + i, args.derived, base) for i, n in enumerate(sizes) if n]
    print(f"fuzz: {args.examples} inputs per target in {chunks} chunk(s), seeds "
          f"{args.seed}..{args.seed + chunks - 1}, {args.jobs} process(es)", flush=True)
    reports = {name: Report(name) for name in wanted}
    start = time.perf_counter()
    with multiprocessing.get_context("spawn").Pool(args.jobs) as pool:
        for done, chunk in enumerate(pool.imap_unordered(fuzz_chunk, tasks), 1):
            reports[chunk.name].merge(chunk)
            print(f"  chunk {done}/{len(tasks)}: {chunk.name} {chunk.inputs} inputs in "
                  f"{chunk.seconds:.1f} s, {len(chunk.failures)} failure(s)", flush=True)
    failed = False
    for name in wanted:
        failed |= _print(reports[name], args.examples)
    total = sum(r.inputs for r in reports.values())
    print(f"total: {total} inputs in {time.perf_counter() - start:.1f} s wall "
          f"({'FAILURES' if failed else 'no failure'})", flush=True)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
