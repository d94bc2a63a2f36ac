"""A Zenoh router in a process of its own, for the router-restart fault of ``experiment faults``.

``python -m telerehab.experiments.zenoh_router --listen tcp/127.0.0.1:7450`` opens a Zenoh
session in ``router`` mode (Zenoh's own routing: what ``zenohd`` runs, without its plugins),
listening on the endpoint, multicast scouting off; it prints ``router ready`` once listening and
runs until SIGTERM or SIGINT. Both sides of a session then join it as ``client`` (see the
README's "Safety cases").
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
from collections.abc import Sequence
from typing import Final

import zenoh

READY_LINE: Final = "router ready"


def main(argv: Sequence[str] | None = None) -> int:
    """Run the router until SIGTERM or SIGINT; exit status 0, or 2 if it cannot listen."""
    parser = argparse.ArgumentParser(prog="python -m telerehab.experiments.zenoh_router")
    parser.add_argument("--listen", required=True, help="endpoint, e.g. tcp/127.0.0.1:7450")
    args = parser.parse_args(argv)
    config = zenoh.Config()
    for key, value in (
        ("mode", "router"),
        ("listen/endpoints", [args.listen]),
        ("scouting/multicast/enabled", False),
    ):
        config.insert_json5(key, json.dumps(value))
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda signum, frame: stop.set())
    try:
        session = zenoh.open(config)
    except zenoh.ZError as exc:
        print(f"router: cannot listen on {args.listen}: {exc}", file=sys.stderr)
        return 2
    print(READY_LINE, flush=True)
    try:
        while not stop.wait(0.5):
            pass
    finally:
        session.close()  # type: ignore[no-untyped-call]  # untyped in stub
    return 0


if __name__ == "__main__":
    sys.exit(main())
