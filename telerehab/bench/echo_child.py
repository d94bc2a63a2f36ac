"""The benchmark's handle on an echo child: start it, read its stdout, stop it, watch it."""

import logging
import queue
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from types import TracebackType
from typing import Final, Self

from telerehab.bench.rtt_protocol import (
    DONE,
    ECHO_MODULE,
    EXIT_TIMEOUT_S,
    EchoCounts,
    EchoRole,
)
from telerehab.errors import LinkTimeoutError, TelerehabError, TransportError

_LOG = logging.getLogger(__name__)

REPLY_TIMEOUT_S: Final = 5.0
"""Longest wait for one reply before the ping-pong is abandoned [s]."""
WATCHDOG_PERIOD_S: Final = 0.1
"""How often the watchdog checks the child and the reply count [s]."""


class EchoChild:
    """A running echo child: its stdout lines are read by a thread; closing its stdin stops it."""

    def __init__(self, role: EchoRole, port: int, session_id: str) -> None:
        self._role = role
        self._proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                ECHO_MODULE,
                role,
                "--port",
                str(port),
                "--session-id",
                session_id,
            ],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )
        self._lines: queue.SimpleQueue[str | None] = queue.SimpleQueue()
        self._reader = threading.Thread(target=self._read_lines, name=f"{role}-stdout", daemon=True)
        self._reader.start()

    @property
    def returncode(self) -> int | None:
        """The child's exit code; None while it runs."""
        return self._proc.poll()

    def expect(self, word: str, timeout_s: float) -> list[str]:
        """Wait for a stdout line whose first word is ``word``; other lines are logged.

        Args:
            word: the first word of the line awaited.
            timeout_s: longest wait [s].

        Returns:
            The line's other words.

        Raises:
            LinkTimeoutError: if no such line came within ``timeout_s``.
            TransportError: if the child closed its stdout (exited) first.
        """
        deadline_s = time.monotonic() + timeout_s
        while True:
            remaining_s = deadline_s - time.monotonic()
            try:
                line = self._lines.get(timeout=max(remaining_s, 0.0))
            except queue.Empty:
                raise LinkTimeoutError(
                    f"{self._role} child (pid {self._proc.pid}) did not print {word!r} "
                    f"within timeout_s={timeout_s}"
                ) from None
            if line is None:
                raise TransportError(
                    f"{self._role} child exited with rc={self._proc.wait()} "
                    f"before printing {word!r} (see its stderr)"
                )
            fields = line.split()
            if fields and fields[0] == word:
                return fields[1:]
            _LOG.info("%s child: %s", self._role, line)

    def finish(self, timeout_s: float) -> EchoCounts:
        """Close the child's stdin, read its counts and wait until it exits.

        Args:
            timeout_s: longest wait for the counts [s].

        Returns:
            The counts the child printed.

        Raises:
            LinkTimeoutError: if the child did not report within ``timeout_s``.
            TransportError: if it exited without reporting, or with a non-zero code.
        """
        self._close_stdin()
        fields = dict(field.split("=", 1) for field in self.expect(DONE, timeout_s))
        counts = EchoCounts(**{name: int(value) for name, value in fields.items()})
        returncode = self._proc.wait(timeout_s)
        if returncode != 0:
            raise TransportError(f"{self._role} child exited with rc={returncode}")
        return counts

    def close(self) -> None:
        """Make sure the child is gone: close its stdin, then SIGTERM, then SIGKILL."""
        self._close_stdin()
        try:
            self._proc.wait(EXIT_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            _LOG.warning("%s child did not exit on end of stdin; terminating it", self._role)
            self._proc.terminate()
            try:
                self._proc.wait(EXIT_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait()
        self._reader.join(EXIT_TIMEOUT_S)
        if self._proc.stdout is not None:
            self._proc.stdout.close()

    def _close_stdin(self) -> None:
        stdin = self._proc.stdin
        if stdin is not None and not stdin.closed:
            try:
                stdin.close()
            except BrokenPipeError:
                pass  # the child is gone already; close() reaps it

    def _read_lines(self) -> None:
        stdout = self._proc.stdout
        if stdout is not None:
            for line in stdout:
                self._lines.put(line.rstrip("\n"))
        self._lines.put(None)


class Watchdog:
    """Interrupts a blocked receive when the child dies or replies stop coming."""

    def __init__(
        self, child: EchoChild, interrupt: Callable[[], None], reply_timeout_s: float
    ) -> None:
        self._child = child
        self._interrupt = interrupt
        self._reply_timeout_s = reply_timeout_s
        self._beats = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="rtt-watchdog", daemon=True)
        self.reason: str | None = None
        self.timed_out = False

    @property
    def beats(self) -> int:
        """Replies counted so far."""
        return self._beats

    def beat(self) -> None:
        """Count one reply (called by the ping loop, cheap)."""
        self._beats += 1

    def __enter__(self) -> Self:
        self._thread.start()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self._stop.set()
        self._thread.join()

    def _run(self) -> None:
        last_beats = -1
        last_change_s = time.monotonic()
        while not self._stop.wait(WATCHDOG_PERIOD_S):
            now_s = time.monotonic()
            returncode = self._child.returncode
            if returncode is not None:
                self.reason = f"the echo child exited with rc={returncode}"
            elif self._beats != last_beats:
                last_beats, last_change_s = self._beats, now_s
                continue
            elif now_s - last_change_s > self._reply_timeout_s:
                self.reason = f"no reply within reply_timeout_s={self._reply_timeout_s}"
                self.timed_out = True
            else:
                continue
            self._interrupt()
            return


def interrupted(watchdog: Watchdog, exc: Exception) -> TelerehabError:
    """The error to raise when the ping loop was woken by the watchdog (or Zenoh failed)."""
    message = f"ping-pong stopped after {watchdog.beats} replies: {watchdog.reason or exc}"
    return LinkTimeoutError(message) if watchdog.timed_out else TransportError(message)
