"""Two Linux network namespaces joined by a veth pair, standing in for two separate hosts.

Typical use in a test (the fixture skips, with the reason, where namespaces cannot be made).
Pytest imports this package as ``harness`` (``tests/`` has no ``__init__.py``, so its rootdir-style
``prepend`` import mode puts ``tests/`` on ``sys.path``); inside ``tests/harness`` use ``.netns``::

    from tests.harness.netns import NetnsPair, harness_command, netns_pair_fixture  # noqa: F401
    from tests.harness.netns import popen_in, read_ready_line, stop_process

    @pytest.mark.integration
    def test_across_hosts(netns_pair: NetnsPair) -> None:
        argv = harness_command("echo", "server", "--listen", f"{netns_pair.ip_b}:0")
        server = popen_in(netns_pair.ns_b, argv, stdout=subprocess.PIPE)
        try:
            address = read_ready_line(server, "echo ready ", timeout_s=10.0)
            ...
        finally:
            stop_process(server)

Namespace names embed the pid and a random suffix (``trh-<pid>-<hex4>-a``); the veth ends are
created directly inside the namespaces, so nothing is added to the root namespace and the veth
disappears with its namespaces. Addresses are ``10.213.X.1/30`` and ``10.213.X.2/30``; they exist
only inside the pair, so even equal ``X`` in concurrent pairs cannot collide.
"""

import contextlib
import logging
import os
import secrets
import selectors
import shutil
import subprocess
import sys
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from types import TracebackType
from typing import IO, Any, Literal, Self

import pytest

logger = logging.getLogger(__name__)

REPO_ROOT = Path(__file__).resolve().parents[2]
"""Default working directory of commands run in a namespace, so ``-m tests.harness.…`` resolves."""

_IP_TIMEOUT_S = 10.0
_IP_FALLBACKS = ("/usr/sbin/ip", "/sbin/ip", "/usr/bin/ip", "/bin/ip")


class NetnsError(RuntimeError):
    """A namespace command failed; the message carries the command, exit code and stderr."""


class ReadyTimeoutError(NetnsError, TimeoutError):
    """A child process did not print its ready line in time."""


def _ip_binary() -> str | None:
    found = shutil.which("ip")
    if found is not None:
        return found
    return next((path for path in _IP_FALLBACKS if os.access(path, os.X_OK)), None)


def _require_ip() -> str:
    ip = _ip_binary()
    if ip is None:
        raise NetnsError("`ip` (iproute2) not found on PATH nor in " + ", ".join(_IP_FALLBACKS))
    return ip


def _describe_failure(argv: Sequence[str], returncode: int, stdout: str, stderr: str) -> str:
    output = (stderr.strip() or stdout.strip() or "(no output)")[-2000:]
    return f"`{' '.join(argv)}` exited with {returncode}: {output}"


def _ip(*args: str) -> str:
    """Run ``ip ARGS``; returns stdout, raises ``NetnsError`` with stderr on failure."""
    argv = [_require_ip(), *args]
    try:
        proc = subprocess.run(
            argv, capture_output=True, text=True, timeout=_IP_TIMEOUT_S, check=False
        )
    except subprocess.TimeoutExpired as exc:
        raise NetnsError(f"`{' '.join(argv)}` did not finish within {_IP_TIMEOUT_S} s") from exc
    if proc.returncode != 0:
        raise NetnsError(_describe_failure(argv, proc.returncode, proc.stdout, proc.stderr))
    return proc.stdout


def list_netns() -> set[str]:
    """Return the names of the named network namespaces (``ip netns list``)."""
    return {line.split()[0] for line in _ip("netns", "list").splitlines() if line.strip()}


def _unique_token() -> str:
    """Return ``<pid>-<hex4>``: distinct across processes and across pairs of one process."""
    return f"{os.getpid()}-{secrets.token_hex(2)}"


def netns_available() -> str | None:
    """Check that network namespaces with a veth pair can be made here.

    Makes a probe namespace, runs this Python inside it with ``ip netns exec`` and adds a veth
    pair in it, then deletes it.

    Returns:
        None when they can; otherwise why not, including the stderr of the failed command.
    """
    if not sys.platform.startswith("linux"):
        return f"network namespaces need Linux, this is {sys.platform}"
    if os.geteuid() != 0:
        return f"not root (euid {os.geteuid()}); `ip netns add` needs CAP_SYS_ADMIN"
    if _ip_binary() is None:
        return "`ip` (iproute2) not found on PATH nor in " + ", ".join(_IP_FALLBACKS)
    token = _unique_token()
    probe = f"trh-{token}-p"
    if_name = "vp" + token.replace("-", "")
    try:
        _ip("netns", "add", probe)
    except NetnsError as exc:
        return str(exc)
    try:
        _ip("netns", "exec", probe, sys.executable, "-S", "-c", "")
        _ip(
            "-n", probe, "link", "add", if_name + "a", "type", "veth", "peer", "name", if_name + "b"
        )
    except NetnsError as exc:
        return str(exc)
    finally:
        try:
            _ip("netns", "delete", probe)
        except NetnsError as exc:
            logger.warning("could not delete probe namespace %s: %s", probe, exc)
    return None


def harness_command(module: Literal["echo", "relay"], *args: str) -> list[str]:
    """Return the argv running ``tests.harness.<module>`` with this interpreter.

    It needs the repository root as working directory, which is ``popen_in``'s and ``run_in``'s
    default.
    """
    return [sys.executable, "-m", f"tests.harness.{module}", *args]


def popen_in(ns: str, argv: Sequence[str], **kwargs: Any) -> subprocess.Popen[Any]:
    """Start ``argv`` inside namespace ``ns`` (``ip netns exec NS ARGV``).

    ``ip netns exec`` execs the command in place, so the returned process *is* the command:
    ``terminate()`` signals it directly.

    Args:
        ns: namespace name.
        argv: command and arguments.
        **kwargs: passed to ``subprocess.Popen``; ``cwd`` defaults to ``REPO_ROOT``.

    Returns:
        The started process; stop it with ``stop_process`` in a ``finally``.
    """
    kwargs.setdefault("cwd", REPO_ROOT)
    return subprocess.Popen([_require_ip(), "netns", "exec", ns, *argv], **kwargs)


def run_in(
    ns: str, argv: Sequence[str], timeout_s: float, *, check: bool = True
) -> subprocess.CompletedProcess[str]:
    """Run ``argv`` inside namespace ``ns`` to completion, capturing text output.

    Args:
        ns: namespace name.
        argv: command and arguments; runs in ``REPO_ROOT``.
        timeout_s: the command is killed after this long [s].
        check: raise on a non-zero exit status.

    Returns:
        The completed process with ``stdout`` and ``stderr`` as text.

    Raises:
        NetnsError: ``check`` and the command failed; the message carries its stderr.
        subprocess.TimeoutExpired: it ran longer than ``timeout_s`` (it has been killed).
    """
    full_argv = [_require_ip(), "netns", "exec", ns, *argv]
    proc = subprocess.run(
        full_argv, capture_output=True, text=True, timeout=timeout_s, cwd=REPO_ROOT, check=False
    )
    if check and proc.returncode != 0:
        raise NetnsError(_describe_failure(full_argv, proc.returncode, proc.stdout, proc.stderr))
    return proc


def read_ready_line(proc: subprocess.Popen[Any], prefix: str, timeout_s: float) -> str:
    """Wait for a line starting with ``prefix`` on the child's stdout; return the rest of it.

    Other lines before it are skipped. Reads the pipe's file descriptor directly (unbuffered), so
    ``proc`` must have been started with ``stdout=subprocess.PIPE``.

    Args:
        proc: the child process.
        prefix: for example ``"relay ready "``.
        timeout_s: how long to wait [s].

    Returns:
        The line after ``prefix``, stripped, for example ``"127.0.0.1:40123"``.

    Raises:
        ReadyTimeoutError: no such line within ``timeout_s``.
        NetnsError: the child closed its stdout (exited) first.
    """
    stdout: IO[Any] | None = proc.stdout
    if stdout is None:
        raise ValueError("read_ready_line needs a process started with stdout=subprocess.PIPE")
    fd = stdout.fileno()
    deadline_s = time.monotonic() + timeout_s
    pending = b""
    with selectors.DefaultSelector() as selector:
        selector.register(fd, selectors.EVENT_READ)
        while True:
            while b"\n" in pending:
                line, pending = pending.split(b"\n", 1)
                text = line.decode(errors="replace").strip()
                if text.startswith(prefix.strip()):
                    return text[len(prefix.strip()) :].strip()
            remaining_s = deadline_s - time.monotonic()
            if remaining_s <= 0.0 or not selector.select(remaining_s):
                raise ReadyTimeoutError(
                    f"{proc.args!r} printed no {prefix!r} line within {timeout_s} s"
                    f" (partial output {pending[-200:]!r})"
                )
            chunk = os.read(fd, 4096)
            if not chunk:
                returncode = proc.wait(timeout=1.0)
                raise NetnsError(
                    f"{proc.args!r} exited with {returncode} before printing {prefix!r}"
                    f" (output {pending[-200:]!r})"
                )
            pending += chunk


def stop_process(proc: subprocess.Popen[Any], timeout_s: float = 3.0) -> int:
    """Terminate ``proc`` (SIGTERM), kill it if it outlives ``timeout_s``, close its pipes.

    Args:
        proc: the process, possibly already exited.
        timeout_s: grace period after SIGTERM [s].

    Returns:
        Its exit status (negative: killed by that signal).
    """
    try:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                logger.warning("%r ignored SIGTERM for %s s, killing it", proc.args, timeout_s)
                proc.kill()
                proc.wait()
    finally:
        for pipe in (proc.stdin, proc.stdout, proc.stderr):
            if pipe is not None:
                pipe.close()
    return proc.returncode


class NetnsPair:
    """Two fresh network namespaces ``ns_a`` and ``ns_b`` joined by a veth pair.

    Entering (or ``open()``) creates them, brings up ``lo`` and the veth ends, assigns
    ``ip_a``/``ip_b`` and proves a TCP connection from ``ns_a`` to ``ip_b``; exiting (or
    ``close()``) deletes both namespaces, also after an exception or a failed ``open()``.

    Attributes:
        ns_a: name of the first namespace.
        ns_b: name of the second namespace.
        ip_a: address of the veth end in ``ns_a``.
        ip_b: address of the veth end in ``ns_b``.
        if_a: name of the veth end in ``ns_a`` (<= 15 characters).
        if_b: name of the veth end in ``ns_b``.
        prefix_len: netmask length of both addresses.

    Args:
        connect_timeout_s: how long the connectivity check may take [s].
    """

    prefix_len = 30

    def __init__(self, connect_timeout_s: float = 5.0) -> None:
        token = _unique_token()
        self.ns_a = f"trh-{token}-a"
        self.ns_b = f"trh-{token}-b"
        self.if_a = f"v{token.replace('-', '')}a"  # <= 1 + 7 + 4 + 1 = 13 characters
        self.if_b = f"v{token.replace('-', '')}b"
        subnet = 1 + secrets.randbelow(254)
        self.ip_a = f"10.213.{subnet}.1"
        self.ip_b = f"10.213.{subnet}.2"
        self._connect_timeout_s = connect_timeout_s
        self._created: list[str] = []

    def open(self) -> Self:
        """Create, configure and check the pair; returns ``self``.

        Raises:
            NetnsError: a step failed (nothing is left behind); the message carries its stderr.
        """
        try:
            for ns in (self.ns_a, self.ns_b):
                _ip("netns", "add", ns)
                self._created.append(ns)
            _ip(
                "link", "add", self.if_a, "netns", self.ns_a,
                "type", "veth", "peer", "name", self.if_b, "netns", self.ns_b,
            )  # fmt: skip
            for ns, if_name, ip in (
                (self.ns_a, self.if_a, self.ip_a),
                (self.ns_b, self.if_b, self.ip_b),
            ):
                _ip("-n", ns, "addr", "add", f"{ip}/{self.prefix_len}", "dev", if_name)
                _ip("-n", ns, "link", "set", "lo", "up")
                _ip("-n", ns, "link", "set", if_name, "up")
            self._check_tcp_a_to_b()
        except BaseException:
            self.close()
            raise
        return self

    def close(self) -> None:
        """Delete the namespaces (idempotent); the veth pair goes with them.

        Processes still running inside keep their namespace alive, unnamed, until they exit:
        stop them first.

        Raises:
            NetnsError: a namespace could not be deleted.
        """
        failures: list[str] = []
        while self._created:
            ns = self._created.pop()
            try:
                _ip("netns", "delete", ns)
            except NetnsError as exc:
                failures.append(str(exc))
        if failures:
            raise NetnsError("; ".join(failures))

    def __enter__(self) -> Self:
        return self.open()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        try:
            self.close()
        except NetnsError:
            if exc is None:
                raise
            logger.exception("cleanup of %s/%s failed while handling %r", self.ns_a, self.ns_b, exc)

    def _check_tcp_a_to_b(self) -> None:
        server = popen_in(
            self.ns_b,
            harness_command("echo", "server", "--listen", f"{self.ip_b}:0"),
            stdout=subprocess.PIPE,
        )
        try:
            address = read_ready_line(server, "echo ready ", self._connect_timeout_s)
            run_in(
                self.ns_a,
                harness_command(
                    "echo", "client", "--target", address, "--count", "1", "--warmup", "0",
                    "--connect-timeout-s", str(self._connect_timeout_s),
                ),
                timeout_s=self._connect_timeout_s + 5.0,
            )  # fmt: skip
        except (NetnsError, subprocess.TimeoutExpired) as exc:
            raise NetnsError(f"no TCP connection from {self.ns_a} to {self.ip_b}: {exc}") from exc
        finally:
            stop_process(server)


@pytest.fixture(name="netns_pair")
def netns_pair_fixture() -> Iterator[NetnsPair]:
    """Yield an open ``NetnsPair``, or skip the test with the reason namespaces are unavailable.

    Registered under the name ``netns_pair``; import ``netns_pair_fixture`` into a test module
    (``# noqa: F401``) and request ``netns_pair``.
    """
    with netns_pair_or_skip() as pair:
        yield pair


@contextlib.contextmanager
def netns_pair_or_skip() -> Iterator[NetnsPair]:
    """Yield an open ``NetnsPair``; skip the calling test if namespaces are unavailable."""
    reason = netns_available()
    if reason is not None:
        pytest.skip(f"needs Linux network namespaces with veth: {reason}")
    with NetnsPair() as pair:
        yield pair
