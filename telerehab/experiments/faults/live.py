"""One fault's live session: the sides' configs, their processes, a watch on the feedback.

The processes run through :mod:`telerehab.harness`; this module adds what the faults need on
top: the Zenoh reconnect settings, a router topology, a recording slave, events read from the
slave's feedback stream and the lines the processes logged.
"""

from __future__ import annotations

import json
import logging
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

from telerehab.data import Dataset
from telerehab.errors import LinkTimeoutError
from telerehab.experiments.faults.plan import FaultName, FaultRunError, FaultsConfig
from telerehab.harness import Child, Pair, PairConfigs, loopback_endpoint, write_pair_configs
from telerehab.link.codec import decode_feedback
from telerehab.link.keys import feedback_key
from telerehab.link.messages import FeedbackFlags, FeedbackMsg, MessageRejectedError
from telerehab.link.zenoh_transport import ZenohConfig, ZenohTransport

_LOG = logging.getLogger(__name__)

F64 = NDArray[np.float64]
_SAFE_HOLD: Final = int(FeedbackFlags.SAFE_HOLD)
_RECORDING: Final = int(FeedbackFlags.RECORDING)
_ZENOH_RETRY: Final = {
    "connect": {
        "retry": {"period_init_ms": 20, "period_max_ms": 200, "period_increase_factor": 1.5}
    }
}
"""The Zenoh file every process of a run gets: reconnect to a lost peer or router every 20 ms,
backing off to 200 ms (Zenoh's default starts at 1 s and doubles to 4 s)."""
_LOG_EVENTS: Final = {
    "safe_hold": ("telerehab.robot.side", "slave safe hold at"),
    "engaged": ("telerehab.robot.side", "slave engaged at"),
    "stream_takeover": ("telerehab.link.receiver", "took over stream epoch"),
    "feedback_lost": ("telerehab.teleoperator.side", "master: feedback lost"),
    "episode_recovered": ("telerehab.process", ": recovered "),
    "episode_finished": ("telerehab.robot.recording", " complete: "),
}
"""What the runs log, counted per fault: (logger, text) of each kind of line (see the README)."""


def held(msg: FeedbackMsg) -> bool:
    """Whether a feedback message says the slave is in safe hold."""
    return bool(msg.flags & _SAFE_HOLD)


def recording(msg: FeedbackMsg) -> bool:
    """Whether a feedback message says the slave is recording."""
    return bool(msg.flags & _RECORDING)


class FeedbackWatch:
    """A Zenoh peer (or client) of the session reading the slave's feedback stream.

    A ring channel: it never holds the slave back; events are states that last (a hold, a
    drawer opening), so dropping old samples loses nothing that matters here.
    """

    def __init__(self, config: ZenohConfig, session_id: str) -> None:
        self._transport = ZenohTransport(config)
        self._subscription = self._transport.subscribe(feedback_key(session_id))
        self.latest: FeedbackMsg | None = None
        self.recording_seen = False
        """Whether a feedback message carried the RECORDING flag."""

    def wait_for(
        self, pred: Callable[[FeedbackMsg], bool], timeout_s: float, what: str
    ) -> FeedbackMsg:
        """The first feedback message satisfying ``pred``.

        Raises:
            FaultRunError: none within ``timeout_s`` (naming ``what``).
        """
        deadline = time.monotonic() + timeout_s
        while (remaining := deadline - time.monotonic()) > 0.0:
            try:
                payloads = self._subscription.wait(min(remaining, 0.5))
            except LinkTimeoutError:
                continue
            for payload in payloads:
                try:
                    msg = decode_feedback(payload)
                except MessageRejectedError:
                    continue
                self.latest = msg
                self.recording_seen = self.recording_seen or recording(msg)
                if pred(msg):
                    return msg
        raise FaultRunError(f"{what}: not seen in the feedback within {timeout_s:.0f} s")

    def poll(self) -> FeedbackMsg | None:
        """Take what arrived, without waiting; the newest message seen so far."""
        for payload in self._subscription.drain():
            try:
                msg = decode_feedback(payload)
            except MessageRejectedError:
                continue
            self.latest = msg
        return self.latest

    def close(self) -> None:
        """Close its Zenoh session."""
        self._transport.close()


@dataclass
class SideRun:
    """One side process's saved results (None if it was killed before it could save)."""

    label: str
    signals: dict[str, F64] | None
    stats: dict[str, Any] | None


class LiveSession:
    """One fault's session: configs, the child processes, the feedback watch, the dataset.

    Args:
        work: the fault's folder (configs, logs, each process's signals, the dataset).
        fault: which fault (names the session).
        cfg: the experiment's settings.
        router: the sides join a Zenoh router as clients instead of peering directly.
        impairment: ``[link.impairment]`` keys of both sides.
        slave_clock: ``[clock]`` keys of the slave.
    """

    def __init__(
        self,
        work: Path,
        fault: FaultName,
        cfg: FaultsConfig,
        *,
        router: bool = False,
        impairment: dict[str, Any] | None = None,
        slave_clock: dict[str, Any] | None = None,
    ) -> None:
        work.mkdir(parents=True, exist_ok=True)
        self.work = work
        self.cfg = cfg
        self.session_id = f"faults-{fault.replace('_', '-')}-{cfg.seed}"
        self.endpoint = loopback_endpoint()
        self.dataset = work / "dataset"
        zenoh_file = work / "zenoh.json5"
        zenoh_file.write_text(json.dumps(_ZENOH_RETRY, indent=2) + "\n")
        net: dict[str, Any] = {"zenoh_config_file": str(zenoh_file)}
        slave_net = dict(net, mode="client", connect=[self.endpoint]) if router else net
        master_net = dict(net, mode="client") if router else net
        imp = impairment or {}
        slave: dict[str, Any] = {
            "seed": cfg.seed, "link": {"network": slave_net, "impairment": imp}
        }
        if slave_clock:
            slave["clock"] = slave_clock
        self.configs: PairConfigs = write_pair_configs(
            work,
            self.session_id,
            listen=[] if router else [self.endpoint],
            connect=[self.endpoint],
            slave=slave,
            master={"seed": cfg.seed, "link": {"network": master_net, "impairment": imp}},
        )
        self.slave_toml = self.configs.slave_toml
        self.master_toml = self.configs.master_toml
        self.pair = Pair(work, self.configs)
        self._watch_config = ZenohConfig(
            mode="client" if router else "peer",
            listen_endpoints=(),
            connect_endpoints=(self.endpoint,),
            config_file=str(zenoh_file),
            subscriber_channel="ring",
            subscription_capacity=256,
        )
        self._watch: FeedbackWatch | None = None

    @property
    def watch(self) -> FeedbackWatch:
        """The feedback watch (opened at first use)."""
        if self._watch is None:
            self._watch = FeedbackWatch(self._watch_config, self.session_id)
        return self._watch

    def _side(self, role: str, label: str, extra: list[str]) -> Child:
        args = ["-v", "--clock", "realtime", "--seed", str(self.cfg.seed),
                "--participant", str(self.cfg.participant), *extra]
        return self.pair.start("slave" if role == "slave" else "master", args, label=label)

    def start_slave(self, label: str) -> Child:
        """A recording slave (until stopped; at most 10 min)."""
        return self._side(
            "slave", label, ["--duration-s", "600", "--record", str(self.dataset)]
        )

    def start_master(self, label: str, trial: int) -> Child:
        """A master running one demonstration of ``trial_s``."""
        return self._side(
            "master", label, ["--duration-s", str(self.cfg.trial_s), "--trial", str(trial)]
        )

    def start_router(self, label: str) -> Child:
        """The Zenoh router, once it listens.

        Raises:
            FaultRunError: it did not say it was ready within the start timeout.
        """
        from telerehab.experiments.zenoh_router import READY_LINE

        argv = [sys.executable, "-m", "telerehab.experiments.zenoh_router", "--listen",
                self.endpoint]
        child = self.pair.start_child(label, argv)
        deadline = time.monotonic() + self.cfg.start_timeout_s
        while READY_LINE not in child.log_text():
            if not child.running() or time.monotonic() > deadline:
                raise FaultRunError(f"{label} did not start: {child.log_text().strip()}")
            time.sleep(0.01)
        return child

    def wait_for(self, pred: Callable[[FeedbackMsg], bool], what: str) -> FeedbackMsg:
        """The first feedback satisfying ``pred`` within the start timeout."""
        return self.watch.wait_for(pred, self.cfg.start_timeout_s, what)

    def wait_past_trigger(
        self, also: Callable[[FeedbackMsg], bool] = lambda m: True
    ) -> FeedbackMsg:
        """The first feedback with the drawer past the trigger, engaged, and ``also`` true."""
        trigger_m = self.cfg.trigger_drawer_m
        return self.wait_for(
            lambda m: also(m) and m.drawer_position_m >= trigger_m and not held(m),
            f"the drawer past {1e3 * trigger_m:.0f} mm",
        )

    def finish_master(self, child: Child) -> None:
        """Wait for a master's demonstration to end cleanly.

        Raises:
            FaultRunError: it failed.
            SideTimeoutError: it hung (it is killed then).
        """
        code = child.wait(self.cfg.trial_s + self.cfg.start_timeout_s)
        if code != 0:
            raise FaultRunError(f"{child.label} exited {code}: {child.log_text()[-400:]}")

    def stop_slave(self, child: Child) -> None:
        """Stop a slave cleanly (it finishes its episode and saves its signals).

        Raises:
            FaultRunError: it did not stop cleanly.
        """
        code = child.stop()
        if code not in (0, -signal.SIGTERM):
            raise FaultRunError(f"{child.label} exited {code}: {child.log_text()[-400:]}")

    def finished_episodes(self) -> dict[str, str]:
        """Finished (complete or recovered) episodes now on disk: id → SHA-256 of their data."""
        if not (self.dataset / "dataset.json").exists():
            return {}
        dataset = Dataset.open(self.dataset, recover=False)
        return {
            info.episode_id: info.sha256 or ""
            for info in dataset.episodes()
            if info.status in ("complete", "recovered")
        }

    def side_labels(self) -> list[str]:
        """The labels of the sides started, in order."""
        return list(self.pair.sides)

    def result(self, label: str) -> SideRun:
        """What a side process saved (signals, statistics), if it could."""
        side = self.pair.sides[label]
        if not side.has_signals():
            return SideRun(label, None, None)
        return SideRun(label, side.signals(), side.stats() if side.has_stats() else None)

    def logged(self) -> dict[str, int]:
        """How many lines of each kind of :data:`_LOG_EVENTS` the processes logged."""
        lines = [line for child in self.pair.children for line in child.log_text().splitlines()]
        return {
            name: sum(1 for line in lines if f" {logger}: " in line and text in line)
            for name, (logger, text) in _LOG_EVENTS.items()
        }

    def close(self) -> None:
        """Stop whatever still runs; close the watch."""
        try:
            self.pair.close()
        finally:
            if self._watch is not None:
                self._watch.close()
