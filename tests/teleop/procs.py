"""Real master and slave processes for the integration tests: a thin adapter on the harness.

The processes run through :mod:`telerehab.harness` (configs written with the config dumper,
output in ``<out>/<role>.log``, SIGTERM then SIGKILL); this keeps the tests' short vocabulary
(``start_side``, ``Side.finish``) and turns a timeout into an assertion.
"""

from __future__ import annotations

import time
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, TypeVar

import numpy as np

from telerehab.harness import Child, SideTimeoutError, side_argv, write_pair_configs
from telerehab.link.zenoh_transport import free_loopback_port

T = TypeVar("T")
STOP_WAIT_S = 10.0
"""How long a side has after SIGTERM in a test's cleanup before it is killed [s]."""


def free_port() -> int:
    """A TCP port free on 127.0.0.1 now."""
    return free_loopback_port()


def session_name(prefix: str) -> str:
    """A session id no other test run uses."""
    return f"{prefix}-{uuid.uuid4().hex[:8]}"


def write_configs(
    folder: Path,
    session: str,
    *,
    listen: str,
    connect: str,
    slave: dict[str, Any] | None = None,
    master: dict[str, Any] | None = None,
) -> tuple[Path, Path]:
    """A slave and a master TOML for one session (the slave listens, the master connects)."""
    configs = write_pair_configs(
        folder, session, listen=[listen], connect=[connect], slave=slave, master=master
    )
    return configs.slave_toml, configs.master_toml


@dataclass
class Side:
    """One side process of a test."""

    role: str
    child: Child
    out: Path

    @property
    def proc(self) -> Any:
        """The ``subprocess.Popen`` (for tests that kill or signal it themselves)."""
        return self.child.proc

    def finish(self, timeout_s: float) -> tuple[int, str]:
        """Wait for it to exit; (exit status, its output). AssertionError if it hangs."""
        try:
            code = self.child.wait(timeout_s)
        except SideTimeoutError:
            raise AssertionError(
                f"{self.role} did not finish; output:\n{self.child.log_text()}"
            ) from None
        return code, self.child.log_text()

    def stop(self) -> None:
        """Stop it if it still runs (SIGTERM, SIGKILL after a while); close its log."""
        self.child.close(STOP_WAIT_S)

    def signals(self) -> dict[str, np.ndarray]:
        """Its saved signals."""
        return self.child.signals()

    def stats(self) -> dict[str, Any]:
        """Its saved statistics."""
        return self.child.stats()


def start_side(
    role: Literal["master", "slave"],
    config: Path,
    out: Path,
    args: Sequence[str],
    *,
    prefix: Sequence[str] = (),
) -> Side:
    """Start one side (optionally under a prefix such as ``ip netns exec NS``)."""
    argv = [*prefix, *side_argv(role, config, out, args)]
    child = Child(role, argv, out / f"{role}.log", role=role, out=out)
    return Side(role, child, out)


class StreamWatch:
    """A test peer connected to the slave, reading one of the session's streams as it runs."""

    def __init__(self, endpoint: str, key: str, *, listen: tuple[str, ...] = ()) -> None:
        from telerehab.link.zenoh_transport import ZenohConfig, ZenohTransport

        self.transport = ZenohTransport(
            ZenohConfig(
                mode="peer",
                listen_endpoints=listen,
                connect_endpoints=(endpoint,),
                subscriber_channel="fifo",
            )
        )
        self.subscription = self.transport.subscribe(key)

    def wait_for(self, decode: Callable[[bytes], T], pred: Callable[[T], bool],
                 timeout_s: float) -> T:
        """The first decoded message that satisfies ``pred``; AssertionError at the deadline."""
        deadline = time.monotonic() + timeout_s
        while (remaining := deadline - time.monotonic()) > 0.0:
            try:
                payloads = self.subscription.wait(remaining)
            except TimeoutError:
                break
            for payload in payloads:
                msg = decode(payload)
                if pred(msg):
                    return msg
        raise AssertionError(f"no message satisfied the condition within {timeout_s} s")

    def close(self) -> None:
        self.transport.close()
