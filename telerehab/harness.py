"""Start, watch and stop a master/slave pair of real OS processes (``python -m slave|master``).

Experiments, benchmarks, tools and integration tests all run the two programs the same way
through this module: one loopback port, one TOML per side written with
:mod:`telerehab.config.dump`, each side's output in a log file, its ``<role>_stats.json`` and
``<role>.npz`` read back, and every process stopped (SIGTERM, then SIGKILL) whatever happens.
It runs the programs as processes and never imports them.
"""

from __future__ import annotations

import json
import logging
import os
import signal
import subprocess
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, Final, Literal

import numpy as np
from numpy.typing import NDArray

from telerehab.config.dump import to_toml
from telerehab.config.loader import from_mapping
from telerehab.config.master import MasterConfig
from telerehab.config.slave import SlaveConfig
from telerehab.errors import TelerehabError
from telerehab.link.zenoh_transport import free_loopback_port

_LOG = logging.getLogger(__name__)

Role = Literal["master", "slave"]
F64 = NDArray[np.float64]

TERM_WAIT_S: Final = 30.0
"""How long a side has after SIGTERM to save its files and exit before it is killed [s]."""
KILL_WAIT_S: Final = 10.0
"""How long to wait for a SIGKILLed process to be reaped [s]."""
CLOSE_TERM_WAIT_S: Final = 5.0
"""SIGTERM grace when cleaning up after a run that failed [s]."""


class SideTimeoutError(TelerehabError, RuntimeError):
    """A process did not exit within its timeout (it has been killed)."""


def loopback_endpoint() -> str:
    """A Zenoh TCP endpoint on a port free on 127.0.0.1 now."""
    return f"tcp/127.0.0.1:{free_loopback_port()}"


def merged(base: Mapping[str, Any], extra: Mapping[str, Any]) -> dict[str, Any]:
    """``base`` with ``extra`` laid over it, tables merged key by key (neither is changed)."""
    out = dict(base)
    for key, value in extra.items():
        old = out.get(key)
        if isinstance(value, Mapping) and isinstance(old, Mapping):
            out[key] = merged(old, value)
        else:
            out[key] = value
    return out


def write_side_config(path: Path, role: Role, tables: Mapping[str, Any]) -> Path:
    """Validate ``{table: {key: value}}`` as a side's config and write it as TOML.

    Raises:
        ConfigError: a key or value the side's config does not allow.
    """
    cls: type[SlaveConfig] | type[MasterConfig] = SlaveConfig if role == "slave" else MasterConfig
    cfg = from_mapping(cls, tables, str(path))
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(to_toml(cfg))
    return path


@dataclass(frozen=True, slots=True)
class PairConfigs:
    """Both sides' TOML files of one session.

    Attributes:
        slave_toml: the slave's config file.
        master_toml: the master's config file.
        session_id: the session both name.
    """

    slave_toml: Path
    master_toml: Path
    session_id: str

    def toml(self, role: Role) -> Path:
        """The config file of ``role``."""
        return self.slave_toml if role == "slave" else self.master_toml


def write_pair_configs(
    folder: Path,
    session_id: str,
    *,
    listen: Sequence[str],
    connect: Sequence[str],
    slave: Mapping[str, Any] | None = None,
    master: Mapping[str, Any] | None = None,
) -> PairConfigs:
    """``slave.toml`` (listening) and ``master.toml`` (connecting) of one session in ``folder``.

    Args:
        folder: where the files go (created).
        session_id: ``link.session_id`` of both.
        listen: the slave's ``link.network.listen`` endpoints.
        connect: the master's ``link.network.connect`` endpoints.
        slave: more of the slave's tables, laid over the above (``{"link": {"network": ...}}``).
        master: the same for the master.
    """
    base_slave = {"link": {"session_id": session_id, "network": {"listen": list(listen)}}}
    base_master = {"link": {"session_id": session_id, "network": {"connect": list(connect)}}}
    return PairConfigs(
        write_side_config(folder / "slave.toml", "slave", merged(base_slave, slave or {})),
        write_side_config(folder / "master.toml", "master", merged(base_master, master or {})),
        session_id,
    )


def side_argv(role: Role, config: Path | None, out: Path, args: Sequence[str]) -> list[str]:
    """The command line of one side (``--config`` left out when ``config`` is None)."""
    cfg = ["--config", str(config)] if config is not None else []
    return [sys.executable, "-m", role, *cfg, "--out", str(out), *args]


class Child:
    """One child process (a side, a router), its stdout and stderr in a log file.

    Args:
        label: its name in the run (``slave``, ``master2``, ``router``).
        argv: the command.
        log_path: where its output goes.
        role: the side it runs, None for another program.
        out: the side's ``--out`` folder (its signals and statistics).
    """

    def __init__(
        self,
        label: str,
        argv: Sequence[str],
        log_path: Path,
        *,
        role: Role | None = None,
        out: Path | None = None,
    ) -> None:
        self.label = label
        self.role = role
        self.out = out
        self.log_path = log_path
        log_path.parent.mkdir(parents=True, exist_ok=True)
        self._log = log_path.open("w")
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        try:
            self.proc = subprocess.Popen(
                list(argv), stdout=self._log, stderr=subprocess.STDOUT, env=env, text=True
            )
        except BaseException:
            self._log.close()
            raise
        self.killed = False
        """Whether :meth:`kill` ended it (a fault), rather than a clean stop."""

    @property
    def pid(self) -> int:
        """Its process id."""
        return self.proc.pid

    def running(self) -> bool:
        """Whether it has not exited yet."""
        return self.proc.poll() is None

    @property
    def returncode(self) -> int | None:
        """Its exit status, None while it runs."""
        return self.proc.poll()

    def kill(self, kill_wait_s: float = KILL_WAIT_S) -> None:
        """SIGKILL it (a crash, on purpose) and reap it."""
        self.proc.send_signal(signal.SIGKILL)
        self.proc.wait(timeout=kill_wait_s)
        self.killed = True

    def wait(self, timeout_s: float) -> int:
        """Wait for it to exit; its exit status.

        Raises:
            SideTimeoutError: it did not exit within ``timeout_s`` (it is killed then).
        """
        try:
            return self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=KILL_WAIT_S)
            raise SideTimeoutError(
                f"{self.label} did not finish within {timeout_s:.0f} s (log {self.log_path})"
            ) from None

    def stop(self, term_wait_s: float = TERM_WAIT_S) -> int:
        """SIGTERM it (a clean stop: a side saves its signals) and wait; its exit status.

        Raises:
            SideTimeoutError: it did not exit within ``term_wait_s`` (it is killed then).
        """
        if self.running():
            self.proc.send_signal(signal.SIGTERM)
        return self.wait(term_wait_s)

    def close(self, term_wait_s: float = CLOSE_TERM_WAIT_S) -> None:
        """Stop it if it still runs (SIGTERM, SIGKILL after ``term_wait_s``); close its log."""
        try:
            if self.running():
                _LOG.debug("%s still running at close: stopping it", self.label)
                self.stop(term_wait_s)
        except SideTimeoutError as exc:
            _LOG.warning("%s", exc)
        finally:
            self._log.close()

    def log_text(self) -> str:
        """Its output so far."""
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(errors="replace")

    def out_file(self, suffix: str) -> Path:
        """The side's ``<role><suffix>`` in its ``--out`` folder (``.npz``, ``_stats.json``)."""
        if self.role is None or self.out is None:
            raise TelerehabError(f"{self.label} is not a side: it saves no results")
        return self.out / f"{self.role}{suffix}"

    def has_signals(self) -> bool:
        """Whether the side saved its signals (a killed side did not)."""
        return self.out_file(".npz").exists()

    def signals(self) -> dict[str, F64]:
        """The side's saved signals, one array per column (its metadata left out)."""
        with np.load(self.out_file(".npz")) as data:
            return {name: np.asarray(data[name]) for name in data.files if name != "meta_json"}

    def has_stats(self) -> bool:
        """Whether the side saved its statistics."""
        return self.out_file("_stats.json").exists()

    def stats(self) -> dict[str, Any]:
        """The side's saved ``<role>_stats.json``."""
        result: dict[str, Any] = json.loads(self.out_file("_stats.json").read_text())
        return result


class Pair:
    """The processes of one session: start sides and other children; closing stops them all.

    Use it as a context manager (or call :meth:`close` in a ``finally``): no process it
    started outlives it.

    Args:
        work: the folder of the run's logs (and, by default, each side's ``--out``).
        configs: the sides' config files (None: each side's built-in defaults).
        prefix: put before every side's command (e.g. ``ip netns exec NS``).
    """

    def __init__(
        self, work: Path, configs: PairConfigs | None = None, *, prefix: Sequence[str] = ()
    ) -> None:
        work.mkdir(parents=True, exist_ok=True)
        self.work = work
        self.configs = configs
        self.prefix = tuple(prefix)
        self.children: list[Child] = []
        self.sides: dict[str, Child] = {}
        """The sides started, by label."""

    def start(
        self,
        role: Role,
        args: Sequence[str] = (),
        *,
        label: str | None = None,
        out: Path | None = None,
        config: Path | None = None,
        prefix: Sequence[str] | None = None,
    ) -> Child:
        """Start one side.

        Args:
            role: ``"slave"`` or ``"master"``.
            args: more of its command line (``--duration-s``, ``--clock``, ...).
            label: its name in the run, its log's name (default: the role).
            out: its ``--out`` folder (default: ``work/<label>``).
            config: its TOML (default: the pair's file of this role, if any).
            prefix: replaces the pair's prefix for this side.
        """
        name = label or role
        folder = out if out is not None else self.work / name
        toml = config if config is not None else (
            self.configs.toml(role) if self.configs is not None else None
        )
        argv = [*(self.prefix if prefix is None else prefix), *side_argv(role, toml, folder, args)]
        child = Child(name, argv, self.work / f"{name}.log", role=role, out=folder)
        self.children.append(child)
        self.sides[name] = child
        _LOG.debug("started %s (pid %d): %s", name, child.pid, " ".join(argv))
        return child

    def start_child(self, label: str, argv: Sequence[str]) -> Child:
        """Start another program of the run (e.g. a Zenoh router), stopped with the sides."""
        child = Child(label, argv, self.work / f"{label}.log")
        self.children.append(child)
        return child

    def close(self, term_wait_s: float = CLOSE_TERM_WAIT_S) -> None:
        """Stop whatever still runs (SIGTERM, then SIGKILL after ``term_wait_s``)."""
        for child in self.children:
            if child.running():
                child.proc.send_signal(signal.SIGTERM)
        for child in self.children:
            child.close(term_wait_s)

    def __enter__(self) -> Pair:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
