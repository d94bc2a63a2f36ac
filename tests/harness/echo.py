"""TCP echo server and round-trip-time client, for measuring a network path from either end.

Standalone use (for example through ``ip netns exec``)::

    python -m tests.harness.echo server --listen 10.213.7.2:0
    python -m tests.harness.echo client --target 10.213.7.2:PORT --count 50

The server prints ``echo ready HOST:PORT`` once listening and exits with status 0 on SIGTERM or
SIGINT. The client prints one JSON object: ``count``, ``size_bytes`` and the ``median``, ``min``,
``p90`` and ``max`` round-trip times in ms (keys ``median_rtt_ms`` …).
"""

import argparse
import contextlib
import errno
import json
import logging
import socket
import statistics
import sys
import threading
import time
from types import TracebackType
from typing import Self

from .relay import (
    block_termination_signals,
    format_host_port,
    parse_host_port,
    wait_for_termination_signal,
)

logger = logging.getLogger(__name__)

READY_PREFIX = "echo ready "
_RECV_BYTES = 65536
_RETRYABLE_CONNECT_ERRNOS = frozenset({errno.ECONNREFUSED, errno.ENETUNREACH, errno.EHOSTUNREACH})


class EchoMismatchError(AssertionError):
    """The bytes echoed back differ from the bytes sent."""


class EchoServer:
    """Echo every byte back on each accepted TCP connection, one thread per connection.

    A connection is closed once its client half-closes and everything has been echoed.

    Args:
        host: address to listen on.
        port: port to listen on; 0 picks a free one (read it back from ``port``).
    """

    def __init__(self, host: str = "127.0.0.1", port: int = 0) -> None:
        self._listen = (host, port)
        self._lock = threading.Lock()
        self._connections: set[socket.socket] = set()
        self._threads: list[threading.Thread] = []
        self._stopping = False
        self._listener: socket.socket | None = None

    @property
    def address(self) -> tuple[str, int]:
        """The ``(host, port)`` actually listened on.

        Raises:
            RuntimeError: the server is not started.
        """
        if self._listener is None:
            raise RuntimeError("EchoServer is not started; call start() or use it as a context")
        host, port = self._listener.getsockname()[:2]
        return str(host), int(port)

    @property
    def port(self) -> int:
        """The port actually listened on."""
        return self.address[1]

    def start(self) -> Self:
        """Listen and start accepting; returns ``self``.

        Raises:
            OSError: the address cannot be bound.
        """
        family = socket.AF_INET6 if ":" in self._listen[0] else socket.AF_INET
        self._listener = socket.create_server(self._listen, family=family)
        thread = threading.Thread(
            target=self._accept_loop, args=(self._listener,), name="echo-accept", daemon=True
        )
        self._threads.append(thread)
        thread.start()
        return self

    def stop(self, timeout_s: float = 2.0) -> None:
        """Stop accepting, close every connection and join the threads (idempotent).

        Args:
            timeout_s: total time allowed for joining the threads [s].
        """
        deadline_s = time.monotonic() + timeout_s
        with self._lock:
            self._stopping = True
            connections = list(self._connections)
            threads = list(self._threads)
        listener, self._listener = self._listener, None
        if listener is not None:
            with contextlib.suppress(OSError):  # wakes the blocked accept() on Linux
                listener.shutdown(socket.SHUT_RDWR)
        for conn in connections:
            with contextlib.suppress(OSError):  # wakes the blocked recv(); may be closed already
                conn.shutdown(socket.SHUT_RDWR)
        for thread in threads:
            thread.join(max(0.0, deadline_s - time.monotonic()))
        if listener is not None:
            listener.close()

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.stop()

    def _accept_loop(self, listener: socket.socket) -> None:
        while True:
            try:
                conn, _ = listener.accept()
            except OSError as exc:
                with self._lock:
                    if self._stopping:
                        return
                logger.warning("echo accept failed, continuing: %s", exc)
                continue
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            thread = threading.Thread(target=self._serve, args=(conn,), name="echo", daemon=True)
            with self._lock:
                if self._stopping:
                    conn.close()
                    return
                self._connections.add(conn)
                self._threads = [t for t in self._threads if t.is_alive()] + [thread]
            thread.start()

    def _serve(self, conn: socket.socket) -> None:
        try:
            while True:
                chunk = conn.recv(_RECV_BYTES)
                if not chunk:
                    return
                conn.sendall(chunk)
        except OSError as exc:
            logger.debug("echo connection ended: %s", exc)
        finally:
            with self._lock:
                self._connections.discard(conn)
            conn.close()


def connect_with_retry(host: str, port: int, timeout_s: float) -> socket.socket:
    """Open a TCP connection with TCP_NODELAY, retrying while refused or unreachable.

    Args:
        host: address to connect to.
        port: port to connect to.
        timeout_s: give up after this long [s].

    Returns:
        The connected socket, blocking, without timeout.

    Raises:
        TimeoutError: not connected within ``timeout_s``; the message carries the last error.
        OSError: a non-retryable connection error.
    """
    deadline_s = time.monotonic() + timeout_s
    while True:
        remaining_s = deadline_s - time.monotonic()
        try:
            sock = socket.create_connection((host, port), timeout=max(remaining_s, 0.01))
        except OSError as exc:
            if exc.errno not in _RETRYABLE_CONNECT_ERRNOS and not isinstance(exc, TimeoutError):
                raise
            if time.monotonic() + 0.01 >= deadline_s:
                raise TimeoutError(
                    f"no TCP connection to {format_host_port(host, port)} within {timeout_s} s: "
                    f"{exc}"
                ) from exc
            time.sleep(0.01)
            continue
        sock.settimeout(None)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        return sock


def recv_exactly(sock: socket.socket, n_bytes: int) -> bytes:
    """Read exactly ``n_bytes`` from ``sock``.

    Raises:
        ConnectionError: the peer closed the connection first.
    """
    buffer = bytearray(n_bytes)
    view = memoryview(buffer)
    n_read = 0
    while n_read < n_bytes:
        n = sock.recv_into(view[n_read:])
        if n == 0:
            raise ConnectionError(f"connection closed after {n_read} of {n_bytes} bytes")
        n_read += n
    return bytes(buffer)


def measure_rtt_s(
    host: str,
    port: int,
    count: int,
    *,
    size_bytes: int = 200,
    warmup: int = 5,
    connect_timeout_s: float = 5.0,
    io_timeout_s: float = 5.0,
) -> list[float]:
    """Measure round-trip times to an echo server, one message in flight at a time.

    Args:
        host: echo server (or relay) address.
        port: its port.
        count: number of timed round trips.
        size_bytes: message size [B].
        warmup: untimed round trips first (connection and thread start-up).
        connect_timeout_s: see ``connect_with_retry`` [s].
        io_timeout_s: timeout of each send and receive [s].

    Returns:
        ``count`` round-trip times [s], in the order measured.

    Raises:
        EchoMismatchError: an echo differs from the message sent.
        TimeoutError: no connection, or no echo within ``io_timeout_s``.
    """
    rtts_s: list[float] = []
    with connect_with_retry(host, port, connect_timeout_s) as sock:
        sock.settimeout(io_timeout_s)
        for i in range(warmup + count):
            message = bytes([i % 256]) * size_bytes
            t_send_s = time.monotonic()
            sock.sendall(message)
            echoed = recv_exactly(sock, size_bytes)
            t_back_s = time.monotonic()
            if echoed != message:
                raise EchoMismatchError(
                    f"round trip {i}: sent {message[:8]!r}…, got {echoed[:8]!r}…"
                )
            if i >= warmup:
                rtts_s.append(t_back_s - t_send_s)
    return rtts_s


def summarize_rtts_ms(rtts_s: list[float], size_bytes: int) -> dict[str, float | int]:
    """Summarize round-trip times [s] as the client's JSON fields (times in ms)."""
    rtts_ms = sorted(rtt_s * 1e3 for rtt_s in rtts_s)
    return {
        "count": len(rtts_ms),
        "size_bytes": size_bytes,
        "median_rtt_ms": statistics.median(rtts_ms),
        "min_rtt_ms": rtts_ms[0],
        "p90_rtt_ms": rtts_ms[min(len(rtts_ms) - 1, int(0.9 * len(rtts_ms)))],
        "max_rtt_ms": rtts_ms[-1],
    }


def _parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="python -m tests.harness.echo")
    modes = parser.add_subparsers(dest="mode", required=True)
    server = modes.add_parser("server", help="echo server; prints 'echo ready HOST:PORT'")
    server.add_argument("--listen", required=True, type=parse_host_port, help="HOST:PORT")
    client = modes.add_parser("client", help="measure round trips, print JSON in ms")
    client.add_argument("--target", required=True, type=parse_host_port, help="HOST:PORT")
    client.add_argument("--count", type=int, default=50)
    client.add_argument("--size-bytes", type=int, default=200)
    client.add_argument("--warmup", type=int, default=5)
    client.add_argument("--connect-timeout-s", type=float, default=5.0)
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    """Run the server until SIGTERM/SIGINT, or run the client once; returns the exit status."""
    args = _parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="echo: %(levelname)s %(message)s")
    if args.mode == "client":
        if args.count < 1 or args.size_bytes < 1:
            print("echo: --count and --size-bytes must be >= 1", file=sys.stderr)
            return 2
        target_host, target_port = args.target
        try:
            rtts_s = measure_rtt_s(
                target_host,
                target_port,
                args.count,
                size_bytes=args.size_bytes,
                warmup=args.warmup,
                connect_timeout_s=args.connect_timeout_s,
            )
        except (OSError, EchoMismatchError) as exc:
            print(
                f"echo: client to {format_host_port(*args.target)} failed: {exc}", file=sys.stderr
            )
            return 1
        print(json.dumps(summarize_rtts_ms(rtts_s, args.size_bytes)), flush=True)
        return 0
    block_termination_signals()  # before any thread starts, so all of them inherit the mask
    try:
        server = EchoServer(*args.listen).start()
    except OSError as exc:
        print(f"echo: cannot listen on {format_host_port(*args.listen)}: {exc}", file=sys.stderr)
        return 1
    try:
        print(f"{READY_PREFIX}{format_host_port(*server.address)}", flush=True)
        wait_for_termination_signal()
    finally:
        server.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
