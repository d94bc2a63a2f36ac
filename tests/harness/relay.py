"""Delaying TCP relay: every byte chunk is held for a fixed per-direction delay, order preserved.

Each accepted connection gets its own connection to the target and two pipes ("forward" is
client → target, "backward" is target → client). A pipe is a reader thread that stamps each chunk
with ``receive_time + delay`` and a writer thread that sleeps until the head chunk's deadline and
writes every chunk that is due. Chunks are therefore pipelined: a chunk read at ``t`` is written at
``t + delay`` however many are in flight. Threads rather than asyncio because asyncio's epoll
timeouts are rounded up to whole milliseconds, while ``time.sleep`` (``clock_nanosleep`` since
Python 3.11) wakes within tens of microseconds; writer threads also cut their timer slack to 1 ns.
Due chunks are coalesced into one write; nothing else is buffered, throttled or reordered.

Run standalone (for example inside a network namespace)::

    python -m tests.harness.relay --listen 127.0.0.1:0 --target 10.213.7.2:7447 \
        --delay-ms-forward 20 --delay-ms-backward 20

It prints ``relay ready HOST:PORT`` once listening and exits with status 0 on SIGTERM or SIGINT.
"""

import argparse
import contextlib
import ctypes
import logging
import signal
import socket
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass
from types import TracebackType
from typing import Literal, Self

logger = logging.getLogger(__name__)

READY_PREFIX = "relay ready "
_RECV_BYTES = 65536
_DEFAULT_MAX_BUFFERED_BYTES = 64 * 1024 * 1024
_PR_SET_TIMERSLACK = 29  # from <linux/prctl.h>

Direction = Literal["forward", "backward"]


def parse_host_port(text: str) -> tuple[str, int]:
    """Parse ``HOST:PORT`` (``[v6addr]:PORT`` for IPv6).

    Args:
        text: the address, for example ``"10.213.7.2:7447"``.

    Returns:
        ``(host, port)``.

    Raises:
        ValueError: the text has no ``:PORT`` or the port is not an integer in [0, 65535].
    """
    host, sep, port_text = text.rpartition(":")
    if not sep or not host or not port_text.isdigit() or int(port_text) > 65535:
        raise ValueError(f"expected HOST:PORT with PORT in [0, 65535], got {text!r}")
    return host.removeprefix("[").removesuffix("]"), int(port_text)


def format_host_port(host: str, port: int) -> str:
    """Format ``(host, port)`` as ``HOST:PORT``, bracketing IPv6 addresses."""
    return f"[{host}]:{port}" if ":" in host else f"{host}:{port}"


def wait_for_termination_signal() -> signal.Signals:
    """Block until SIGTERM or SIGINT arrives; the signals must already be blocked in all threads.

    Call ``block_termination_signals()`` before starting any thread, so that every thread inherits
    the mask and the signal is left pending for this ``sigwait``.

    Returns:
        The signal that arrived.
    """
    return signal.Signals(signal.sigwait({signal.SIGTERM, signal.SIGINT}))


def block_termination_signals() -> None:
    """Block SIGTERM and SIGINT in the calling thread (and in threads it starts afterwards)."""
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGTERM, signal.SIGINT})


def _sleep_until(deadline_s: float) -> None:
    """Sleep until ``time.monotonic()`` reaches ``deadline_s`` [s]."""
    while True:
        remaining_s = deadline_s - time.monotonic()
        if remaining_s <= 0.0:
            return
        time.sleep(remaining_s)


def _reduce_timer_slack() -> None:
    """Cut this thread's timer slack to 1 ns, so sleeps end ~50 µs closer to their deadline.

    Linux only and best effort: elsewhere, or if ``prctl`` fails, the default slack (50 µs) stays.
    """
    if not sys.platform.startswith("linux"):
        return
    try:
        libc = ctypes.CDLL(None, use_errno=True)
    except OSError as exc:
        logger.debug("no libc for prctl, keeping the default timer slack: %s", exc)
        return
    if libc.prctl(_PR_SET_TIMERSLACK, 1, 0, 0, 0) != 0:
        logger.debug("prctl(PR_SET_TIMERSLACK) failed with errno %d", ctypes.get_errno())


def _set_nodelay(sock: socket.socket) -> None:
    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)


@dataclass(frozen=True)
class PipeStats:
    """What one direction of the relay has forwarded, summed over all connections.

    Attributes:
        n_writes: number of ``sendall`` calls (due chunks are coalesced into one write).
        n_chunks: number of chunks read from the source sockets.
        n_bytes: number of bytes written to the destination sockets.
        max_late_s: worst lateness of a write behind its deadline [s].
    """

    n_writes: int
    n_chunks: int
    n_bytes: int
    max_late_s: float


@dataclass(frozen=True)
class RelayStats:
    """A snapshot of the relay's counters.

    Attributes:
        n_connections: connections accepted and connected to the target so far.
        forward: client → target counters.
        backward: target → client counters.
    """

    n_connections: int
    forward: PipeStats
    backward: PipeStats


class _PipeCounters:
    """Thread-safe accumulator behind ``PipeStats``."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._n_writes = 0
        self._n_chunks = 0
        self._n_bytes = 0
        self._max_late_s = 0.0

    def record(self, n_chunks: int, n_bytes: int, late_s: float) -> None:
        with self._lock:
            self._n_writes += 1
            self._n_chunks += n_chunks
            self._n_bytes += n_bytes
            self._max_late_s = max(self._max_late_s, late_s)

    def snapshot(self) -> PipeStats:
        with self._lock:
            return PipeStats(self._n_writes, self._n_chunks, self._n_bytes, self._max_late_s)


class _Pipe:
    """One direction of one connection: a reader that stamps chunks, a writer that releases them."""

    def __init__(
        self,
        connection: "_Connection",
        src: socket.socket,
        dst: socket.socket,
        delay_s: float,
        counters: _PipeCounters,
        max_buffered_bytes: int,
    ) -> None:
        self._connection = connection
        self._src = src
        self._dst = dst
        self._delay_s = delay_s
        self._counters = counters
        self._max_buffered_bytes = max_buffered_bytes
        self._cond = threading.Condition(threading.Lock())
        self._queue: deque[tuple[float, bytes]] = deque()  # (deadline [s], chunk); b"" is EOF
        self._buffered_bytes = 0
        self._closed = False

    def close(self) -> None:
        """Make both threads return at their next wake-up, dropping what is still queued."""
        with self._cond:
            self._closed = True
            self._cond.notify_all()

    def read_loop(self) -> None:
        try:
            while True:
                try:
                    chunk = self._src.recv(_RECV_BYTES)
                except OSError as exc:
                    logger.debug("relay read failed, aborting the connection: %s", exc)
                    self._connection.abort()
                    return
                deadline_s = time.monotonic() + self._delay_s
                with self._cond:
                    # Backpressure only when the destination stops draining a large backlog.
                    while self._buffered_bytes >= self._max_buffered_bytes and not self._closed:
                        self._cond.wait()
                    if self._closed:
                        return
                    self._queue.append((deadline_s, chunk))
                    self._buffered_bytes += len(chunk)
                    self._cond.notify_all()
                if not chunk:
                    return
        finally:
            self._connection.thread_exited()

    def write_loop(self) -> None:
        _reduce_timer_slack()
        try:
            while True:
                with self._cond:
                    while not self._queue and not self._closed:
                        self._cond.wait()
                    if self._closed:
                        return
                    head_deadline_s = self._queue[0][0]
                _sleep_until(head_deadline_s)
                with self._cond:
                    if self._closed:
                        return
                    now_s = time.monotonic()
                    batch: list[bytes] = []
                    eof = False
                    while self._queue and self._queue[0][0] <= now_s:
                        _, chunk = self._queue.popleft()
                        if not chunk:
                            eof = True
                            break
                        batch.append(chunk)
                    n_bytes = sum(len(chunk) for chunk in batch)
                    self._buffered_bytes -= n_bytes
                    self._cond.notify_all()
                if batch:
                    try:
                        self._dst.sendall(batch[0] if len(batch) == 1 else b"".join(batch))
                    except OSError as exc:
                        logger.debug("relay write failed, aborting the connection: %s", exc)
                        self._connection.abort()
                        return
                    self._counters.record(len(batch), n_bytes, now_s - head_deadline_s)
                if eof:
                    # Half-close: the peer may still send in the other direction.
                    with contextlib.suppress(OSError):  # the peer may already have gone
                        self._dst.shutdown(socket.SHUT_WR)
                    return
        finally:
            self._connection.thread_exited()


class _Connection:
    """A client socket, its target socket, two pipes and their four threads."""

    def __init__(
        self,
        relay: "DelayRelay",
        client: socket.socket,
        target: socket.socket,
        pipes: tuple[tuple[float, _PipeCounters], tuple[float, _PipeCounters]],
        max_buffered_bytes: int,
    ) -> None:
        (delay_forward_s, forward_counters), (delay_backward_s, backward_counters) = pipes
        self._relay = relay
        self._sockets = (client, target)
        self._lock = threading.Lock()
        self._aborted = False
        self._pipes = (
            _Pipe(self, client, target, delay_forward_s, forward_counters, max_buffered_bytes),
            _Pipe(self, target, client, delay_backward_s, backward_counters, max_buffered_bytes),
        )
        self._threads = [
            threading.Thread(target=loop, name=f"relay-{name}", daemon=True)
            for pipe in self._pipes
            for loop, name in ((pipe.read_loop, "read"), (pipe.write_loop, "write"))
        ]
        self._n_alive = len(self._threads)

    def start(self) -> None:
        for thread in self._threads:
            thread.start()

    def abort(self) -> None:
        """Tear the connection down in both directions, waking every blocked thread."""
        with self._lock:
            if self._aborted:
                return
            self._aborted = True
        for pipe in self._pipes:
            pipe.close()
        for sock in self._sockets:
            with contextlib.suppress(OSError):  # already shut down or closed by the peer
                sock.shutdown(socket.SHUT_RDWR)

    def thread_exited(self) -> None:
        with self._lock:
            self._n_alive -= 1
            last = self._n_alive == 0
        if last:
            for sock in self._sockets:
                sock.close()
            self._relay._forget(self)

    def join(self, deadline_s: float) -> None:
        for thread in self._threads:
            if thread.ident is not None:
                thread.join(max(0.0, deadline_s - time.monotonic()))


class DelayRelay:
    """A TCP relay that holds each direction's bytes for a constant delay.

    Use as a context manager (``with DelayRelay(...) as relay: relay.port``) or call ``start()``
    and ``stop()``. Target connections are opened from the accept thread, one per client.

    Args:
        listen_host: address to listen on, for example ``"127.0.0.1"``.
        listen_port: port to listen on; 0 picks a free one (read it back from ``port``).
        target_host: address to connect to for each accepted client.
        target_port: port to connect to.
        delay_s_forward: delay added to client → target bytes [s], >= 0.
        delay_s_backward: delay added to target → client bytes [s], >= 0.
        connect_timeout_s: timeout of each connection to the target [s].
        max_buffered_bytes: per-direction backlog above which reading pauses; only reached when
            the destination stops draining, so it bounds memory, not throughput.

    Raises:
        ValueError: a delay is negative, a port is outside [0, 65535] (target: [1, 65535]), or a
            timeout or the buffer size is not positive.
    """

    def __init__(
        self,
        listen_host: str,
        listen_port: int,
        target_host: str,
        target_port: int,
        delay_s_forward: float,
        delay_s_backward: float,
        *,
        connect_timeout_s: float = 5.0,
        max_buffered_bytes: int = _DEFAULT_MAX_BUFFERED_BYTES,
    ) -> None:
        if not 0 <= listen_port <= 65535:
            raise ValueError(f"listen_port must be in [0, 65535], got {listen_port}")
        if not 1 <= target_port <= 65535:
            raise ValueError(f"target_port must be in [1, 65535], got {target_port}")
        for name, delay_s in (
            ("delay_s_forward", delay_s_forward),
            ("delay_s_backward", delay_s_backward),
        ):
            if not delay_s >= 0.0:  # also rejects NaN
                raise ValueError(f"{name} must be >= 0 s, got {delay_s}")
        if not connect_timeout_s > 0.0:
            raise ValueError(f"connect_timeout_s must be > 0 s, got {connect_timeout_s}")
        if max_buffered_bytes <= 0:
            raise ValueError(f"max_buffered_bytes must be > 0, got {max_buffered_bytes}")
        self._listen = (listen_host, listen_port)
        self._target = (target_host, target_port)
        self._delays_s = (delay_s_forward, delay_s_backward)
        self._connect_timeout_s = connect_timeout_s
        self._max_buffered_bytes = max_buffered_bytes
        self._counters = (_PipeCounters(), _PipeCounters())
        self._lock = threading.Lock()
        self._connections: set[_Connection] = set()
        self._n_connections = 0
        self._stopping = False
        self._listener: socket.socket | None = None
        self._accept_thread: threading.Thread | None = None

    @property
    def address(self) -> tuple[str, int]:
        """The ``(host, port)`` actually listened on.

        Raises:
            RuntimeError: the relay is not started.
        """
        if self._listener is None:
            raise RuntimeError("DelayRelay is not started; call start() or use it as a context")
        host, port = self._listener.getsockname()[:2]
        return str(host), int(port)

    @property
    def port(self) -> int:
        """The port actually listened on (useful with ``listen_port=0``)."""
        return self.address[1]

    def start(self) -> Self:
        """Listen and start accepting; returns ``self``.

        Raises:
            RuntimeError: already started.
            OSError: the listen address cannot be bound.
        """
        if self._listener is not None:
            raise RuntimeError("DelayRelay is already started")
        listener = socket.create_server(self._listen, family=_family_of(self._listen[0]))
        _set_nodelay(listener)
        self._listener = listener
        self._accept_thread = threading.Thread(
            target=self._accept_loop, args=(listener,), name="relay-accept", daemon=True
        )
        self._accept_thread.start()
        return self

    def stop(self, timeout_s: float = 2.0) -> None:
        """Stop accepting, abort every open connection and join the threads (idempotent).

        Args:
            timeout_s: total time allowed for joining the threads [s].
        """
        deadline_s = time.monotonic() + timeout_s
        with self._lock:
            self._stopping = True
            connections = list(self._connections)
        listener, self._listener = self._listener, None
        if listener is not None:
            with contextlib.suppress(OSError):  # wakes the blocked accept() on Linux
                listener.shutdown(socket.SHUT_RDWR)
            if self._accept_thread is not None:
                self._accept_thread.join(max(0.0, deadline_s - time.monotonic()))
            listener.close()
        for connection in connections:
            connection.abort()
        for connection in connections:
            connection.join(deadline_s)

    def stats(self) -> RelayStats:
        """Return a snapshot of what has been forwarded so far."""
        forward, backward = self._counters
        with self._lock:
            n_connections = self._n_connections
        return RelayStats(n_connections, forward.snapshot(), backward.snapshot())

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.stop()

    def _forget(self, connection: _Connection) -> None:
        with self._lock:
            self._connections.discard(connection)

    def _accept_loop(self, listener: socket.socket) -> None:
        while True:
            try:
                client, _ = listener.accept()
            except OSError as exc:
                with self._lock:
                    if self._stopping:
                        return
                logger.warning("relay accept failed, continuing: %s", exc)
                continue
            self._open_connection(client)

    def _open_connection(self, client: socket.socket) -> None:
        try:
            target = socket.create_connection(self._target, timeout=self._connect_timeout_s)
        except OSError as exc:
            logger.warning("relay cannot connect to %s: %s", format_host_port(*self._target), exc)
            client.close()
            return
        target.settimeout(None)
        _set_nodelay(client)
        _set_nodelay(target)
        forward, backward = self._counters
        connection = _Connection(
            self,
            client,
            target,
            ((self._delays_s[0], forward), (self._delays_s[1], backward)),
            self._max_buffered_bytes,
        )
        with self._lock:
            if self._stopping:
                client.close()
                target.close()
                return
            self._connections.add(connection)
            self._n_connections += 1
        connection.start()


def _family_of(host: str) -> socket.AddressFamily:
    return socket.AF_INET6 if ":" in host else socket.AF_INET


def _parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="python -m tests.harness.relay",
        description="TCP relay adding a constant delay per direction.",
    )
    parser.add_argument("--listen", required=True, type=parse_host_port, help="HOST:PORT, 0 = any")
    parser.add_argument("--target", required=True, type=parse_host_port, help="HOST:PORT")
    parser.add_argument("--delay-ms-forward", type=float, default=0.0, help="client → target [ms]")
    parser.add_argument("--delay-ms-backward", type=float, default=0.0, help="target → client [ms]")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    """Run the relay until SIGTERM or SIGINT; returns the process exit status."""
    args = _parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="relay: %(levelname)s %(message)s")
    block_termination_signals()  # before any thread starts, so all of them inherit the mask
    (listen_host, listen_port), (target_host, target_port) = args.listen, args.target
    try:
        relay = DelayRelay(
            listen_host,
            listen_port,
            target_host,
            target_port,
            args.delay_ms_forward * 1e-3,
            args.delay_ms_backward * 1e-3,
        )
        relay.start()
    except (ValueError, OSError) as exc:
        print(f"relay: cannot start on {format_host_port(*args.listen)}: {exc}", file=sys.stderr)
        return 1
    try:
        print(f"{READY_PREFIX}{format_host_port(*relay.address)}", flush=True)
        received = wait_for_termination_signal()
    finally:
        relay.stop()
    stats = relay.stats()
    print(
        f"relay: stopped by {received.name}; {stats.n_connections} connections, "
        f"forward {stats.forward.n_bytes} B max late {stats.forward.max_late_s * 1e3:.3f} ms, "
        f"backward {stats.backward.n_bytes} B max late {stats.backward.max_late_s * 1e3:.3f} ms",
        file=sys.stderr,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
