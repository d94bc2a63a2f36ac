"""``python -m telerehab.viz.worker``: owns a Rerun recording and draws what a side streams to it.

Started by :class:`telerehab.viz.live.LiveStream`; reads frames (:mod:`telerehab.viz.protocol`)
on stdin until the end frame or end of file, then finishes the recording and exits. Ctrl-C in
the terminal reaches it too and is ignored: the control process ends it by closing the pipe,
after its last rows.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import signal
import sys
from collections.abc import Sequence
from typing import Final

import numpy as np

from telerehab.errors import MessageError, TelerehabError
from telerehab.viz.protocol import SourceInfo, read_frames
from telerehab.viz.sink import APP_ID
from telerehab.viz.spec import parse_sink_spec

_NICE: Final = 10
_FILE_FLUSH_S: Final = 1.0
"""A file is written in chunks of a second per series: fewer calls, less CPU, smaller files."""
_LIVE_FLUSH_S: Final = 0.25
"""A viewer is sent a quarter second at a time (its lag behind the session)."""
_LOG = logging.getLogger("telerehab.viz.worker")


def _yield_the_cpu() -> None:
    """Run only on CPU time the control loops leave: SCHED_IDLE on Linux, else nice +10.

    Set before rerun is imported, so its threads (batcher, file writer, gRPC) inherit it.
    """
    idle = getattr(os, "SCHED_IDLE", None)
    if idle is not None:
        try:
            os.sched_setscheduler(0, idle, os.sched_param(0))
            return
        except OSError:
            pass
    try:
        os.nice(_NICE)
    except OSError:  # pragma: no cover - raising one's own nice value is always allowed
        pass


def main(argv: Sequence[str] | None = None) -> int:
    """Run the worker; exit 0, or 2 with one line when the sink cannot be opened."""
    parser = argparse.ArgumentParser(prog="python -m telerehab.viz.worker")
    parser.add_argument("--spec", required=True)
    parser.add_argument("--recording-id", required=True)
    parser.add_argument("--role", required=True)
    parser.add_argument("--bind", default="127.0.0.1")
    parser.add_argument("--signal-hz", type=float, default=0.0, help="0: every tick")
    args = parser.parse_args(argv)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _yield_the_cpu()
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    from telerehab.viz.rerun_sink import RerunSink
    from telerehab.viz.session_logger import SessionLogger

    try:
        sink = RerunSink(
            parse_sink_spec(args.spec),
            app_id=APP_ID,
            recording_id=args.recording_id,
            role=args.role,
            bind=args.bind,
        )
    except TelerehabError as exc:
        print(f"telerehab viz ({args.role}): error: {exc}", file=sys.stderr, flush=True)
        return 2
    loggers: dict[int, SessionLogger] = {}
    try:
        for kind, source, payload in read_frames(sys.stdin.buffer):
            if kind == b"H":
                loggers[source] = SessionLogger(
                    sink,
                    SourceInfo.from_json(payload),
                    signal_hz=args.signal_hz,
                    flush_s=_FILE_FLUSH_S if sink.spec.mode == "save" else _LIVE_FLUSH_S,
                )
                continue
            logger = loggers.get(source)
            if logger is None:
                raise MessageError(f"viz stream: {kind!r} frame of unknown source {source}")
            if kind == b"R":
                rows = np.frombuffer(payload, dtype=np.float64)
                logger.add_rows(rows.reshape(-1, len(logger.info.columns)))
            elif kind == b"P":
                if logger.scene is not None:  # no scene to draw (not a slave): nothing to do
                    poses = np.frombuffer(payload, dtype=np.float64)
                    logger.add_poses(poses.reshape(-1, 3 + logger.scene.model.nq))
            elif kind == b"S":
                logger.link(np.frombuffer(payload, dtype=np.float64))
            elif kind == b"T":
                event = json.loads(payload)
                logger.event(int(event["tick"]), float(event["time_s"]),
                             float(event["wall_time_s"]), str(event["level"]), str(event["text"]))
            else:
                raise MessageError(f"viz stream: unknown frame kind {kind!r}")
            logger.flush()
        for logger in loggers.values():
            logger.flush(force=True)
    except TelerehabError as exc:
        print(f"telerehab viz ({args.role}): error: {exc}", file=sys.stderr, flush=True)
        return 2
    finally:
        sink.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
