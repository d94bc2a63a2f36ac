"""Starting real master and slave processes for the integration tests."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

T = TypeVar("T")


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        port: int = sock.getsockname()[1]
        return port


def session_name(prefix: str) -> str:
    return f"{prefix}-{uuid.uuid4().hex[:8]}"


def write_configs(
    folder: Path,
    session: str,
    *,
    listen: str,
    connect: str,
    slave_extra: str = "",
    master_extra: str = "",
) -> tuple[Path, Path]:
    """A slave and a master TOML for one session (the slave listens, the master connects)."""
    folder.mkdir(parents=True, exist_ok=True)
    slave = folder / "slave.toml"
    master = folder / "master.toml"
    slave.write_text(
        f'[link]\nsession_id = "{session}"\n[link.network]\nlisten = ["{listen}"]\n'
        + slave_extra
    )
    master.write_text(
        f'[link]\nsession_id = "{session}"\n[link.network]\nconnect = ["{connect}"]\n'
        + master_extra
    )
    return slave, master


def side_argv(role: str, config: Path, out: Path, args: Sequence[str]) -> list[str]:
    return [
        sys.executable,
        "-m",
        role,
        "--config",
        str(config),
        "--out",
        str(out),
        *args,
    ]


@dataclass
class Side:
    role: str
    proc: subprocess.Popen[str]
    out: Path

    def finish(self, timeout_s: float) -> tuple[int, str]:
        try:
            stdout, _ = self.proc.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            stdout, _ = self.proc.communicate()
            raise AssertionError(f"{self.role} did not finish; output:\n{stdout}") from None
        return self.proc.returncode, stdout

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()

    def signals(self) -> dict[str, np.ndarray]:
        with np.load(self.out / f"{self.role}.npz") as data:
            return {name: data[name] for name in data.files}

    def stats(self) -> dict[str, Any]:
        result: dict[str, Any] = json.loads((self.out / f"{self.role}_stats.json").read_text())
        return result


def start_side(
    role: str,
    config: Path,
    out: Path,
    args: Sequence[str],
    *,
    prefix: Sequence[str] = (),
) -> Side:
    """Start one side (optionally under a prefix such as ``ip netns exec NS``)."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        [*prefix, *side_argv(role, config, out, args)],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=env,
    )
    return Side(role, proc, out)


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
