"""Round-trip time of the link against a bare Zenoh ping-pong of the same size, in the same run.

Two OS processes on loopback: this one pings, a child started with ``python -m
telerehab.bench.link_rtt echo-raw|echo-link`` answers. The raw pair moves opaque bytes with
plain ``zenoh`` sessions; the link pair goes through the project's link: ``encode``,
:class:`~telerehab.link.endpoint.LinkEndpoint` (zero impairment, sent and released at once),
:class:`~telerehab.link.zenoh_transport.ZenohTransport`, and a
:class:`~telerehab.link.receiver.LinkReceiver` that decodes and checks every message on each side.

Both pairs use the same Zenoh settings (peer mode, one ``tcp/127.0.0.1`` endpoint, multicast
scouting off, express publishers, BLOCK congestion control, FIFO subscriber channels, the same
key expressions), the same threads (here: the main thread, a stdout reader and a watchdog; in
the child: the main thread and a stdin reader; all but the main threads asleep in blocking
calls) and the same receive pattern: a blocking ``recv()`` on the FIFO channel from the main
thread (for the link,
:meth:`~telerehab.link.zenoh_transport.ZenohSubscription.recv_blocking`), which was faster here
than a callback relaying through a queue, and much faster than polling on a two-core host.

The difference between the two medians is the link's Python work (encode, the endpoint,
decode and checks on both sides, building the feedback). Measured inside both processes on a
two-core VM, that work takes two to three times as long per round trip as in a hot loop: it
runs right after each wake-up, on caches and branch predictors churned by the other process's
interpreter, Zenoh's threads and the kernel, so the ratio depends on how busy the host is.
"""

import argparse
import logging
import sys
from collections.abc import Sequence
from typing import Final

import numpy as np

from telerehab.bench.echo_server import run_echo
from telerehab.bench.ping_pong import check_counts, ping_pong_link, ping_pong_raw_zenoh
from telerehab.bench.rtt_protocol import (
    ECHO_MODULE,
    ECHO_ROLES,
    SESSION_ID,
    link_command_bytes,
)
from telerehab.bench.rtt_stats import PingPongRun, RttStats
from telerehab.errors import ConfigError, TelerehabError, TransportError

DEFAULT_BLOCKS: Final = 4
"""Blocks of :func:`run_rtt_bench`: raw and link alternate block by block (ABBA order)."""
RTT_RATIO_TARGET: Final = 1.5
"""Target of link median RTT / raw Zenoh median RTT."""


def run_rtt_bench(
    n_samples: int = 2000,
    warmup: int = 200,
    *,
    n_blocks: int = DEFAULT_BLOCKS,
    port_base: int | None = None,
) -> dict[str, float]:
    """The link's round-trip time against a bare Zenoh ping-pong of the same payload size.

    The two are measured in ``n_blocks`` alternating blocks (raw, link, link, raw, ...), each
    with a fresh child and ``warmup`` unrecorded round trips, so drifts of the machine's load
    weigh on both alike; the samples of all blocks are pooled per kind.

    Args:
        n_samples: round trips recorded per kind, split over the blocks.
        warmup: unrecorded round trips at the start of each block.
        n_blocks: blocks per kind, in [1, n_samples].
        port_base: first TCP port to use (block k uses ``port_base + 2k`` and ``+ 2k + 1``);
            None picks free ports.

    Returns:
        ``raw_*`` and ``link_*`` figures ([µs] and [bytes]), ``samples``,
        ``link_overhead_median_us``, ``rtt_ratio_vs_raw_zenoh`` (link median / raw median),
        ``rtt_p99_ratio_vs_raw_zenoh`` and ``rtt_ratio_target``.

    Raises:
        ConfigError, LinkTimeoutError, TransportError: as the ping-pong functions.
    """
    check_counts(n_samples, warmup)
    if type(n_blocks) is not int or not 1 <= n_blocks <= n_samples:
        raise ConfigError(
            f"n_blocks={n_blocks!r} is invalid; allowed: an integer in [1, n_samples={n_samples}]"
        )
    payload_bytes = link_command_bytes()
    raw_runs: list[PingPongRun] = []
    link_runs: list[PingPongRun] = []
    for block in range(n_blocks):
        count = n_samples // n_blocks + (1 if block < n_samples % n_blocks else 0)
        raw_port = link_port = None
        if port_base is not None:
            raw_port, link_port = port_base + 2 * block, port_base + 2 * block + 1
        for kind in ("raw", "link") if block % 2 == 0 else ("link", "raw"):
            if kind == "raw":
                raw_runs.append(
                    ping_pong_raw_zenoh(count, payload_bytes, warmup=warmup, port_base=raw_port)
                )
            else:
                link_runs.append(ping_pong_link(count, warmup=warmup, port_base=link_port))
    for run in link_runs:
        if run.payload_bytes != payload_bytes:
            raise TransportError(
                f"the link sent {run.payload_bytes}-byte commands; the baseline used "
                f"{payload_bytes} bytes"
            )
    raw = RttStats.from_rtt_ns(np.concatenate([r.rtt_ns for r in raw_runs]), payload_bytes)
    link = RttStats.from_rtt_ns(np.concatenate([r.rtt_ns for r in link_runs]), payload_bytes)
    out: dict[str, float] = {"samples": float(n_samples), "blocks": float(n_blocks)}
    for name, stats in (("raw", raw), ("link", link)):
        out[f"{name}_payload_bytes"] = float(stats.payload_bytes)
        out[f"{name}_median_us"] = stats.median_us
        out[f"{name}_p90_us"] = stats.p90_us
        out[f"{name}_p99_us"] = stats.p99_us
        out[f"{name}_mean_us"] = stats.mean_us
    out["link_feedback_bytes"] = float(link_runs[0].reply_bytes)
    out["link_overhead_median_us"] = link.median_us - raw.median_us
    out["rtt_ratio_vs_raw_zenoh"] = link.median_us / raw.median_us
    out["rtt_p99_ratio_vs_raw_zenoh"] = link.p99_us / raw.p99_us
    out["rtt_ratio_target"] = RTT_RATIO_TARGET
    return out


def _print_bench(result: dict[str, float]) -> None:
    for key in sorted(result):
        print(f"{key}: {result[key]:.3f}")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the entry point: the two echo roles and ``bench``."""
    parser = argparse.ArgumentParser(prog=f"python -m {ECHO_MODULE}", description=__doc__)
    parser.add_argument("-v", "--verbose", action="store_true", help="log at INFO level")
    sub = parser.add_subparsers(dest="command", required=True)
    for role in ECHO_ROLES:
        echo = sub.add_parser(role, help=f"child process: {role} (started by the benchmark)")
        echo.add_argument("--port", type=int, required=True, help="TCP port to listen on")
        echo.add_argument("--session-id", default=SESSION_ID)
    bench = sub.add_parser("bench", help="measure and print the link and raw Zenoh RTTs")
    bench.add_argument("--n-samples", type=int, default=2000)
    bench.add_argument("--warmup", type=int, default=200)
    bench.add_argument("--blocks", type=int, default=DEFAULT_BLOCKS)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run an echo child or the benchmark; exit non-zero with one clear line on a project error.

    Args:
        argv: the arguments (default ``sys.argv[1:]``).

    Returns:
        The exit code.
    """
    args = build_parser().parse_args(argv)
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    try:
        if args.command == "bench":
            _print_bench(run_rtt_bench(args.n_samples, args.warmup, n_blocks=args.blocks))
            return 0
        return run_echo(args.command, args.port, args.session_id)
    except TelerehabError as exc:
        print(f"link_rtt: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
