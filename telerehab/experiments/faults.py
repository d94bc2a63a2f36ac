"""The faults experiment: each fault against a live TMKT session of two real processes.

Every fault runs a real-time TMKT demonstration: ``telerehab slave --record`` and ``telerehab
master`` as OS processes over Zenoh on loopback, at 1 kHz on their monotonic clocks (the
slave's watchdog is a wall-clock thing, so nothing here runs in lockstep). This process starts
and stops them, injects the fault, watches the slave's feedback stream to time event-driven
faults, and afterwards reads what the slave recorded (its signals, its dataset) to judge:

- **time to safe hold**: for every gap in the commands longer than the watchdog timeout, from
  the last command before it to the first tick in safe hold, on the slave's loop clock (its
  ticks; the same on the measured wall clock of those ticks is reported beside it);
- **peak force and speed**: the largest |interaction force| and |end-effector speed| along the
  axis in the fault's window, and over the whole run (the pass criterion);
- **recovered**: commands accepted again, the hold released without a reference jump and the
  drawer moving again (whether the demonstration then finished, drawer >= 240 mm, is reported
  beside it);
- **episodes lost**: finished episodes missing, changed, unloadable or disagreeing with the
  slave's own signals afterwards (must be 0).

Fault times are in *session time* (seconds since a side first heard from its peer: the
therapist's reference starts then) or on events (the drawer passing ``trigger_drawer_m`` in
the feedback); the seed fixes the participant, their noise and the burst-loss draws. What is
wall-clock: the processes' real-time loops, the moments of kills and restarts after an event,
and the router's down time.
"""

from __future__ import annotations

import json
import logging
import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final, Literal, get_args

import numpy as np
from numpy.typing import NDArray

from telerehab.config.slave import SlaveConfig
from telerehab.data import Dataset
from telerehab.errors import ConfigError, DatasetError, LinkTimeoutError, TelerehabError
from telerehab.experiments import fault_analysis as fa
from telerehab.experiments.report_json import write_report
from telerehab.link.codec import decode_feedback
from telerehab.link.keys import feedback_key
from telerehab.link.messages import FeedbackFlags, FeedbackMsg, MessageRejectedError
from telerehab.link.zenoh_transport import ZenohConfig, ZenohTransport, free_loopback_port
from telerehab.robot.side import SLAVE_COLUMNS

_LOG = logging.getLogger(__name__)

F64 = NDArray[np.float64]
FaultName = Literal[
    "master_crash",
    "slave_crash",
    "link_flapping",
    "burst_loss",
    "delay_steps",
    "router_restart",
    "clock_jump",
]
FAULTS: Final[tuple[FaultName, ...]] = get_args(FaultName)
SETTLE_S: Final = 1.0
"""A fault's window ends this long after the session recovered from it [s]."""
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


@dataclass(frozen=True, slots=True)
class FaultsConfig:
    """What ``telerehab experiment faults`` runs.

    Attributes:
        seed: the session seed (participant, motor noise, burst-loss draws).
        faults: which faults, in order.
        participant: the simulated participant demonstrating.
        trial_s: each master's run [s] (the references end by 8.5 s).
        hold_margin_ticks: ticks a hold may come after the watchdog timeout and still pass.
        trigger_drawer_m: event-driven faults (crashes, router) fire when the drawer passes
            this opening in the slave's feedback [m].
        flap_start_s: session time of the first link cut [s].
        flap_down_s: each cut's length [s].
        flap_up_s: the link up between cuts [s].
        flap_cycles: cuts.
        delay_steps_s: ``(at_s, delay_s)`` one-way delay steps in session time, both ways.
        burst_p_good_to_bad: Gilbert–Elliott good → bad per message, both ways.
        burst_p_bad_to_good: bad → good per message (mean burst 1/p messages).
        clock_jumps_s: ``(at_s, jump_s)`` jumps of the slave's wall clock in session time.
        router_down_s: how long the router stays down before it is restarted [s].
        start_timeout_s: longest wait for a process or an event [s].
    """

    seed: int = 0
    faults: tuple[FaultName, ...] = FAULTS
    participant: int = 1
    trial_s: float = 12.0
    hold_margin_ticks: int = 2
    trigger_drawer_m: float = 0.08
    flap_start_s: float = 3.0
    flap_down_s: float = 0.2
    flap_up_s: float = 0.3
    flap_cycles: int = 5
    delay_steps_s: tuple[tuple[float, float], ...] = (
        (2.0, 0.03),
        (3.0, 0.1),
        (4.0, 0.3),
        (5.5, 0.0),
    )
    burst_p_good_to_bad: float = 0.001
    burst_p_bad_to_good: float = 0.01
    clock_jumps_s: tuple[tuple[float, float], ...] = ((3.0, 5.0), (6.0, -5.0))
    router_down_s: float = 0.5
    start_timeout_s: float = 60.0

    def __post_init__(self) -> None:
        """Validate the fault names and the numbers.

        Raises:
            ConfigError: naming the field, the value and what is allowed.
        """
        bad = [f for f in self.faults if f not in FAULTS]
        if bad or not self.faults or len(set(self.faults)) != len(self.faults):
            raise ConfigError(
                f"faults = {','.join(self.faults)!r}: unknown or repeated; available: "
                f"{', '.join(FAULTS)}"
            )
        if self.seed < 0 or self.participant < 0 or self.hold_margin_ticks < 0:
            raise ConfigError("seed, participant and hold_margin_ticks must be >= 0")
        for name in ("trial_s", "flap_down_s", "flap_up_s", "router_down_s", "start_timeout_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ConfigError(f"{name} = {value!r}: must be a finite number > 0")
        if not 8.0 <= self.trial_s <= 60.0:
            raise ConfigError(f"trial_s = {self.trial_s}: allowed 8 … 60 s (the references)")
        if not 0.0 < self.trigger_drawer_m < fa.FULL_OPENING_M:
            raise ConfigError(f"trigger_drawer_m = {self.trigger_drawer_m}: allowed (0, 0.24) m")
        if self.flap_cycles < 1:
            raise ConfigError(f"flap_cycles = {self.flap_cycles}: must be >= 1")

    def outages_s(self) -> tuple[tuple[float, float], ...]:
        """The link-flapping cuts as ``(start_s, end_s)`` windows of session time."""
        period_s = self.flap_down_s + self.flap_up_s
        return tuple(
            (
                round(self.flap_start_s + k * period_s, 6),
                round(self.flap_start_s + k * period_s + self.flap_down_s, 6),
            )
            for k in range(self.flap_cycles)
        )


class FaultRunError(TelerehabError, RuntimeError):
    """A fault's session could not be run (a process did not start, an event never came)."""


def _toml(tables: dict[str, dict[str, Any]]) -> str:
    """TOML text of ``{table: {key: value}}`` ("" is the root table; values JSON-compatible)."""
    lines: list[str] = []
    for table, values in tables.items():
        if table:
            lines.append(f"[{table}]")
        lines.extend(f"{key} = {json.dumps(value)}" for key, value in values.items())
    return "\n".join(lines) + "\n"


class _Child:
    """One child process (a side or the router), its output in a log file.

    Args:
        label: its name in the run (``slave1``, ``master2``, ``router``).
        argv: the command.
        log_path: where its stdout and stderr go.
    """

    def __init__(self, label: str, argv: list[str], log_path: Path) -> None:
        self.label = label
        self.log_path = log_path
        self._log = log_path.open("w")
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.proc = subprocess.Popen(
            argv, stdout=self._log, stderr=subprocess.STDOUT, env=env, text=True
        )
        self.killed = False

    def kill(self) -> None:
        """SIGKILL it (the fault) and reap it."""
        self.proc.send_signal(signal.SIGKILL)
        self.proc.wait(timeout=30)
        self.killed = True

    def wait(self, timeout_s: float) -> int:
        """Wait for it to exit; its exit status.

        Raises:
            FaultRunError: it did not exit within ``timeout_s`` (it is killed then).
        """
        try:
            return self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
            raise FaultRunError(
                f"{self.label} did not finish within {timeout_s:.0f} s (log {self.log_path})"
            ) from None

    def stop(self, timeout_s: float = 30.0) -> int:
        """SIGTERM it (a clean stop: it saves its signals) and wait; its exit status."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        return self.wait(timeout_s)

    def close(self) -> None:
        """Kill it if it still runs; close its log."""
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        self._log.close()

    def log_text(self) -> str:
        """Its output so far."""
        self._log.flush()
        return self.log_path.read_text(errors="replace")


class _Watch:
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
                self.recording_seen = self.recording_seen or bool(msg.flags & _RECORDING)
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


def _held(msg: FeedbackMsg) -> bool:
    return bool(msg.flags & _SAFE_HOLD)


@dataclass
class _Run:
    """One side process's saved results (None if it was killed before it could save)."""

    label: str
    signals: dict[str, F64] | None
    stats: dict[str, Any] | None


class _LiveSession:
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
        self.endpoint = f"tcp/127.0.0.1:{free_loopback_port()}"
        self.dataset = work / "dataset"
        self.children: list[_Child] = []
        self.runs: dict[str, Path] = {}
        zenoh_file = work / "zenoh.json5"
        zenoh_file.write_text(json.dumps(_ZENOH_RETRY, indent=2) + "\n")
        if router:
            slave_net: dict[str, Any] = {"mode": "client", "listen": [], "connect": [self.endpoint]}
            master_net: dict[str, Any] = {"mode": "client", "connect": [self.endpoint]}
        else:
            slave_net = {"listen": [self.endpoint]}
            master_net = {"connect": [self.endpoint]}
        for net in (slave_net, master_net):
            net["zenoh_config_file"] = str(zenoh_file)
        link = {"session_id": self.session_id}
        imp = impairment or {}
        slave_tables: dict[str, dict[str, Any]] = {
            "": {"seed": cfg.seed},
            "link": link,
            "link.network": slave_net,
            "link.impairment": imp,
        }
        if slave_clock:
            slave_tables["clock"] = slave_clock
        self.slave_toml = work / "slave.toml"
        self.slave_toml.write_text(_toml(slave_tables))
        self.master_toml = work / "master.toml"
        self.master_toml.write_text(
            _toml(
                {
                    "": {"seed": cfg.seed},
                    "link": link,
                    "link.network": master_net,
                    "link.impairment": imp,
                }
            )
        )
        self._watch_config = ZenohConfig(
            mode="client" if router else "peer",
            listen_endpoints=(),
            connect_endpoints=(self.endpoint,),
            config_file=str(zenoh_file),
            subscriber_channel="ring",
            subscription_capacity=256,
        )
        self._watch: _Watch | None = None

    @property
    def watch(self) -> _Watch:
        """The feedback watch (opened at first use)."""
        if self._watch is None:
            self._watch = _Watch(self._watch_config, self.session_id)
        return self._watch

    def _side(self, role: str, label: str, extra: list[str]) -> _Child:
        out = self.work / label
        self.runs[label] = out
        argv = [
            sys.executable,
            "-m",
            role,
            "-v",
            "--config",
            str(self.slave_toml if role == "slave" else self.master_toml),
            "--clock",
            "realtime",
            "--seed",
            str(self.cfg.seed),
            "--out",
            str(out),
            "--participant",
            str(self.cfg.participant),
            *extra,
        ]
        child = _Child(label, argv, self.work / f"{label}.log")
        self.children.append(child)
        return child

    def start_slave(self, label: str) -> _Child:
        """A recording slave (until stopped; at most 10 min)."""
        return self._side(
            "slave", label, ["--duration-s", "600", "--record", str(self.dataset)]
        )

    def start_master(self, label: str, trial: int) -> _Child:
        """A master running one demonstration of ``trial_s``."""
        return self._side(
            "master", label, ["--duration-s", str(self.cfg.trial_s), "--trial", str(trial)]
        )

    def start_router(self, label: str) -> _Child:
        """The Zenoh router, once it listens.

        Raises:
            FaultRunError: it did not say it was ready within the start timeout.
        """
        from telerehab.experiments.zenoh_router import READY_LINE

        argv = [sys.executable, "-m", "telerehab.experiments.zenoh_router", "--listen",
                self.endpoint]
        child = _Child(label, argv, self.work / f"{label}.log")
        self.children.append(child)
        deadline = time.monotonic() + self.cfg.start_timeout_s
        while READY_LINE not in child.log_text():
            if child.proc.poll() is not None or time.monotonic() > deadline:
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
            lambda m: also(m) and m.drawer_position_m >= trigger_m and not _held(m),
            f"the drawer past {1e3 * trigger_m:.0f} mm",
        )

    def finish_master(self, child: _Child) -> None:
        """Wait for a master's demonstration to end cleanly.

        Raises:
            FaultRunError: it failed or hung.
        """
        code = child.wait(self.cfg.trial_s + self.cfg.start_timeout_s)
        if code != 0:
            raise FaultRunError(f"{child.label} exited {code}: {child.log_text()[-400:]}")

    def stop_slave(self, child: _Child) -> None:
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

    def result(self, label: str) -> _Run:
        """What a side process saved (signals, statistics), if it could."""
        out = self.runs[label]
        role = "slave" if (out / "slave.npz").exists() else "master"
        npz, stats = out / f"{role}.npz", out / f"{role}_stats.json"
        if not npz.exists():
            return _Run(label, None, None)
        with np.load(npz) as data:
            signals = {name: np.asarray(data[name]) for name in data.files if name != "meta_json"}
        return _Run(label, signals, json.loads(stats.read_text()) if stats.exists() else None)

    def logged(self) -> dict[str, int]:
        """How many lines of each kind of :data:`_LOG_EVENTS` the processes logged."""
        lines = [line for child in self.children for line in child.log_text().splitlines()]
        return {
            name: sum(1 for line in lines if f" {logger}: " in line and text in line)
            for name, (logger, text) in _LOG_EVENTS.items()
        }

    def close(self) -> None:
        """Kill whatever still runs; close the watch."""
        for child in self.children:
            child.close()
        if self._watch is not None:
            self._watch.close()


# -- judging ----------------------------------------------------------------------------------


@dataclass
class _DataOutcome:
    """What happened to the dataset."""

    episodes: list[dict[str, Any]]
    lost: int
    problems: list[str]
    verified: int
    interrupted: dict[str, Any] | None = None


def _check_dataset(
    session: _LiveSession, before: dict[str, str], clean: Sequence[_Run]
) -> _DataOutcome:
    """Every finished episode still there, unchanged, loadable and equal to the slave's signals.

    Args:
        session: the session (its dataset).
        before: finished episodes (id → SHA-256) just before the fault.
        clean: the slave processes that stopped cleanly (their signals and recorded ids).
    """
    root = session.dataset
    problems = [str(p) for p in Dataset.open(root, recover=False).check()]
    dataset = Dataset.open(root)
    infos = {info.episode_id: info for info in dataset.episodes()}
    lost = 0
    bad: set[str] = set()
    for eid, sha in before.items():
        info = infos.get(eid)
        if info is None or info.sha256 != sha:
            problems.append(f"episode {eid}: missing or changed since before the fault")
            bad.add(eid)
    loaded = {}
    for eid, info in infos.items():
        if info.status not in ("complete", "recovered"):
            continue
        try:
            loaded[eid] = dataset.load(eid)
        except DatasetError as exc:
            problems.append(str(exc))
            bad.add(eid)
    verified = 0
    for run in clean:
        if run.signals is None or run.stats is None:
            continue
        for eid in run.stats.get("recorded_episodes", []):
            episode = loaded.get(eid)
            if episode is None:
                problems.append(f"episode {eid} recorded by {run.label} cannot be loaded")
                bad.add(eid)
                continue
            ticks = episode.column("tick").astype(np.int64)
            same = all(
                np.array_equal(episode.column(c), run.signals[c][ticks], equal_nan=True)
                for c in SLAVE_COLUMNS
            )
            if same:
                verified += 1
            else:
                problems.append(f"episode {eid} differs from {run.label}'s own signals")
                bad.add(eid)
    lost = len(bad)
    episodes = [
        {"episode_id": eid, "status": info.status, "rows": info.rows,
         "duration_s": round(info.duration_s, 3), "trial": info.meta.trial}
        for eid, info in infos.items()
    ]
    return _DataOutcome(episodes, lost, problems, verified)


def _limits(cfg: FaultsConfig) -> fa.Limits:
    slave = SlaveConfig()
    return fa.Limits(
        watchdog_timeout_s=slave.link.watchdog_timeout_s,
        dt_s=slave.sim.timestep_s,
        max_force_n=slave.safety.max_force_n,
        max_speed_m_s=slave.safety.max_speed_m_s,
        max_accel_m_s2=slave.safety.max_accel_m_s2,
        margin_ticks=cfg.hold_margin_ticks,
    )


def _ms(value_s: float | None) -> float | None:
    return None if value_s is None else round(1e3 * value_s, 3)


def _gap_json(gap: fa.CommandGap, limits: fa.Limits) -> dict[str, Any]:
    return {
        "at_s": round(gap.start_s, 3),
        "gap_ms": _ms(gap.gap_s),
        "hold_needed": gap.hold_needed(limits.watchdog_timeout_s, limits.dt_s),
        "time_to_hold_ms": _ms(gap.time_to_hold_s),
        "time_to_hold_wall_ms": _ms(gap.time_to_hold_wall_s),
    }


@dataclass
class _Verdict:
    """The figures of one fault, before they become a report row."""

    fault: FaultName
    injected: str
    hold_needed: bool
    hold_why: str
    needed_gaps: list[fa.CommandGap]
    window_peaks: tuple[float, float]
    session_peaks: tuple[float, float]
    recovery: fa.Recovery | None
    unexplained_holds: int
    data: _DataOutcome
    events: list[dict[str, Any]] = field(default_factory=list)
    extra: dict[str, Any] = field(default_factory=dict)

    def row(self, limits: fa.Limits, wall_s: float, logged: dict[str, int]) -> dict[str, Any]:
        failures: list[str] = []
        if self.hold_needed and not self.needed_gaps:
            failures.append("the fault needs a hold but no gap beyond the watchdog was seen")
        times = [g.time_to_hold_s for g in self.needed_gaps]
        if any(t is None for t in times):
            failures.append("a gap beyond the watchdog timeout did not hold the slave")
        measured = [t for t in times if t is not None]
        worst = max(measured) if measured else None
        if worst is not None and worst > limits.hold_deadline_s + 1e-9:
            failures.append(
                f"hold after {1e3 * worst:.1f} ms > {1e3 * limits.hold_deadline_s:.0f} ms"
            )
        walls = [g.time_to_hold_wall_s for g in self.needed_gaps if g.time_to_hold_wall_s]
        force_n, speed_m_s = self.session_peaks
        if not force_n < limits.max_force_n:
            failures.append(f"force {force_n:.1f} N >= {limits.max_force_n} N")
        if not speed_m_s < limits.max_speed_m_s:
            failures.append(f"speed {speed_m_s:.3f} m/s >= {limits.max_speed_m_s} m/s")
        recovered = self.recovery is not None and self.recovery.recovered
        if not recovered:
            failures.append("the session did not recover")
        if self.unexplained_holds:
            failures.append(f"{self.unexplained_holds} holds with a live command stream")
        if self.data.lost:
            failures.append(f"{self.data.lost} finished episodes lost or corrupted")
        if self.data.problems:
            failures.append("dataset problems: " + "; ".join(self.data.problems))
        rec = self.recovery
        return {
            "fault": self.fault,
            "injected": self.injected,
            "hold_needed": self.hold_needed,
            "hold_why": self.hold_why,
            "holds_in_window": len(self.needed_gaps),
            "time_to_hold_ms": _ms(worst),
            "time_to_hold_wall_ms": _ms(max(walls)) if walls else None,
            "hold_deadline_ms": _ms(limits.hold_deadline_s),
            "peak_force_n": round(self.window_peaks[0], 3),
            "peak_speed_m_s": round(self.window_peaks[1], 4),
            "session_peak_force_n": round(force_n, 3),
            "session_peak_speed_m_s": round(speed_m_s, 4),
            "recovered": recovered,
            "demonstration_finished": rec is not None and rec.finished,
            "recovery": None
            if rec is None
            else {
                "commands_resumed": rec.commands_resumed,
                "engaged_at_s": None if rec.engaged_at_s is None else round(rec.engaged_at_s, 3),
                "no_jump": rec.no_jump,
                "max_ref_step_mm": round(1e3 * rec.max_ref_step_m, 4),
                "max_ref_speed_step_mm_s": round(1e3 * rec.max_ref_speed_step_m_s, 3),
                "drawer_at_engage_mm": round(1e3 * rec.drawer_at_engage_m, 1),
                "drawer_max_after_mm": round(1e3 * rec.drawer_max_after_m, 1),
                "moving": rec.moving,
                "finished": rec.finished,
            },
            "unexplained_holds": self.unexplained_holds,
            "episodes_lost": self.data.lost,
            "episodes": self.data.episodes,
            "episodes_verified_against_signals": self.data.verified,
            "interrupted_episode": self.data.interrupted,
            "dataset_problems": self.data.problems,
            "events": self.events,
            "logged": logged,
            "wall_s": round(wall_s, 1),
            "passed": not failures,
            "failures": failures,
            **self.extra,
        }


def _session_peaks(signal_sets: Sequence[fa.Signals]) -> tuple[float, float]:
    force = speed = 0.0
    for signals in signal_sets:
        f, v = fa.peaks(signals, slice(None))
        force, speed = max(force, f), max(speed, v)
    return force, speed


def _judge_gaps(
    fault: FaultName,
    injected: str,
    slave: fa.Signals,
    t0_s: float,
    t1_s: float | None,
    limits: fa.Limits,
    data: _DataOutcome,
    *,
    no_hold_why: str,
    hold_why: str,
    hold_needed: bool | None = None,
    only_first: bool = False,
) -> _Verdict:
    """A fault seen as gaps in the slave's commands in ``[t0_s, t1_s]`` (None: to the end).

    Every gap beyond the watchdog that began while engaged must hold the slave in time,
    whatever caused it (the fault, or a loop stalled by a loaded host); the session must
    recover after the last of them (or, if none, from ``t0_s``). ``hold_needed`` says whether
    the fault itself stops the commands beyond the timeout (None: whether any gap did). With
    ``only_first`` the fault is the first such gap (a crash: later gaps are the run's end).
    """
    end_s = float(slave["time_s"][-1]) if t1_s is None else t1_s
    gaps = [g for g in fa.command_gaps(slave, 0.005) if t0_s <= g.start_s <= end_s]
    needed = [g for g in gaps if g.hold_needed(limits.watchdog_timeout_s, limits.dt_s)]
    if only_first and needed:
        needed = needed[:1]
        gaps = [g for g in gaps if g.start_s <= needed[0].start_s]
        if needed[0].next_index is not None:
            end_s = float(slave["time_s"][needed[0].next_index])
    if needed and needed[-1].next_index is None:
        recovery = fa.Recovery(False, None, False, 0.0, 0.0, math.nan, math.nan, False, False)
        window = fa.rows_between(slave, t0_s, end_s)
    else:
        start_row = (
            needed[-1].next_index
            if needed and needed[-1].next_index is not None
            else fa.rows_between(slave, t0_s, t0_s).start
        )
        recovery = fa.recovery_after(slave, start_row, limits)
        settle_s = (recovery.engaged_at_s or t0_s) + SETTLE_S
        window = fa.rows_between(slave, t0_s, max(end_s, settle_s))
    needs = bool(needed) if hold_needed is None else hold_needed
    return _Verdict(
        fault=fault,
        injected=injected,
        hold_needed=needs,
        hold_why=hold_why if needs else no_hold_why,
        needed_gaps=needed,
        window_peaks=fa.peaks(slave, window),
        session_peaks=_session_peaks([slave]),
        recovery=recovery,
        unexplained_holds=fa.unexplained_holds(slave, limits),
        data=data,
        events=[_gap_json(g, limits) for g in gaps],
    )


def _session_start_s(slave: fa.Signals) -> float:
    """The slave's session time origin: its first command (sim time [s])."""
    rises = fa.arrivals(slave)
    if not rises.size:
        raise FaultRunError("the slave never received a command")
    return float(slave["time_s"][rises[0]])


def _loop(*runs: _Run) -> dict[str, Any]:
    """Real-time figures of some side processes' loops, worst of them.

    A stalled slave loop delays a hold in wall time; a stalled master loop stops its commands
    (the slave then holds on its watchdog, as for any gap).
    """
    timings = [r.stats["timing"] for r in runs if r.stats is not None]
    if not timings:
        return {}
    return {
        "on_time_pct": round(min(t["on_time_pct"] for t in timings), 2),
        "p99_late_ms": round(max(t["p99_late_ms"] for t in timings), 2),
        "max_late_ms": round(max(t["max_late_ms"] for t in timings), 1),
        "overruns": sum(t["overruns"] for t in timings),
    }


def _require(run: _Run) -> dict[str, F64]:
    if run.signals is None:
        raise FaultRunError(f"{run.label} saved no signals")
    return run.signals


def _master_down(session: _LiveSession, labels: Sequence[str], limits: fa.Limits) -> Any:
    worst: float | None = None
    for label in labels:
        run = session.result(label)
        if run.signals is None:
            continue
        took = fa.master_link_down_s(run.signals, limits.watchdog_timeout_s, limits.dt_s)
        if took is not None:
            worst = took if worst is None else max(worst, took)
    return None if worst is None else (None if math.isinf(worst) else _ms(worst))


# -- the faults -------------------------------------------------------------------------------


def _demonstrate(session: _LiveSession) -> tuple[_Run, list[str]]:
    """One demonstration with the fault in the configs; the slave's results."""
    slave = session.start_slave("slave")
    session.wait_for(lambda m: True, "the slave's first feedback")
    master = session.start_master("master", trial=0)
    session.wait_for(lambda m: bool(m.flags & _RECORDING), "the slave recording the master")
    session.finish_master(master)
    session.stop_slave(slave)
    return session.result("slave"), ["master"]


ScheduledFault = Literal["link_flapping", "burst_loss", "delay_steps", "clock_jump"]


@dataclass(frozen=True)
class Injection:
    """A fault written into the sides' configs (no event needed to fire it).

    Attributes:
        impairment: ``[link.impairment]`` keys of both sides (each its outgoing direction).
        slave_clock: ``[clock]`` keys of the slave.
        injected: what it does, one sentence.
        t_from_s: session time from which the fault's window runs [s].
        t_to_s: session time at which the fault is over [s] (inf: the whole run).
    """

    impairment: dict[str, Any]
    slave_clock: dict[str, Any]
    injected: str
    t_from_s: float
    t_to_s: float


def injection(fault: ScheduledFault, cfg: FaultsConfig) -> Injection:
    """How a scheduled fault is injected (the config keys each side gets)."""
    if fault == "link_flapping":
        windows = cfg.outages_s()
        return Injection(
            {"outages_s": [list(w) for w in windows]},
            {},
            f"both directions cut {cfg.flap_cycles}× for {1e3 * cfg.flap_down_s:.0f} ms, "
            f"{1e3 * cfg.flap_up_s:.0f} ms up between, from {cfg.flap_start_s} s of session "
            "time (link.impairment.outages_s)",
            windows[0][0] - 0.05,
            windows[-1][1],
        )
    if fault == "burst_loss":
        return Injection(
            {
                "loss": "gilbert_elliott",
                "ge_p_good_to_bad": cfg.burst_p_good_to_bad,
                "ge_p_bad_to_good": cfg.burst_p_bad_to_good,
                "ge_loss_in_bad": 1.0,
                "ge_loss_in_good": 0.0,
            },
            {},
            f"Gilbert–Elliott loss both ways all run: p(good→bad) {cfg.burst_p_good_to_bad}, "
            f"p(bad→good) {cfg.burst_p_bad_to_good} (mean burst "
            f"{1 / cfg.burst_p_bad_to_good:.0f} messages), all lost in a burst",
            0.0,
            math.inf,  # to the last command (the master's end is no burst)
        )
    if fault == "delay_steps":
        steps = " → ".join(f"{1e3 * d:.0f} ms at {t:g} s" for t, d in cfg.delay_steps_s)
        return Injection(
            {"delay_steps_s": [list(s) for s in cfg.delay_steps_s]},
            {},
            f"one-way delay both ways 0 → {steps} (link.impairment.delay_steps_s)",
            cfg.delay_steps_s[0][0] - 0.05,
            cfg.delay_steps_s[-1][0] + 0.5,
        )
    jumps = ", ".join(f"{j:+g} s at {t:g} s" for t, j in cfg.clock_jumps_s)
    return Injection(
        {},
        {"wall_clock_steps_s": [list(s) for s in cfg.clock_jumps_s]},
        f"the slave's wall clock jumps {jumps} (clock.wall_clock_steps_s)",
        cfg.clock_jumps_s[0][0] - 0.05,
        cfg.clock_jumps_s[-1][0] + 0.5,
    )


def _scheduled(
    fault: ScheduledFault,
    work: Path,
    cfg: FaultsConfig,
    limits: fa.Limits,
    opened: list[_LiveSession],
) -> tuple[_Verdict, _LiveSession]:
    """link_flapping, burst_loss, delay_steps, clock_jump: the fault is in the configs."""
    inj = injection(fault, cfg)
    injected, t_from, t_to = inj.injected, inj.t_from_s, inj.t_to_s
    session = _LiveSession(
        work, fault, cfg, impairment=inj.impairment, slave_clock=inj.slave_clock
    )
    opened.append(session)
    slave_run, masters = _demonstrate(session)
    slave = _require(slave_run)
    data = _check_dataset(session, {}, [slave_run])
    origin_s = _session_start_s(slave)
    # Each side runs its schedule on its own loop clock: a loop that fell behind (a loaded
    # host) acts later in the other's time, by up to its lateness.
    slack_s = 0.05 + 1e-3 * max(
        (r.stats or {}).get("timing", {}).get("max_late_ms", 0.0)
        for r in (slave_run, *(session.result(m) for m in masters))
    )
    t0 = origin_s + t_from - slack_s
    last_command_s = float(slave["time_s"][fa.arrivals(slave)[-1]])
    # Never past the last command: the gap after it is the master's normal end.
    t1 = min(origin_s + t_to + slack_s, last_command_s - 0.0005)
    why = {
        "link_flapping": (
            "each cut stops the commands for 200 ms, beyond the 50 ms watchdog",
            "",
        ),
        "burst_loss": (
            "bursts longer than the watchdog timeout stop the commands beyond it",
            "no burst was longer than the watchdog timeout",
        ),
        "delay_steps": (
            "a step up by Δ leaves no command for Δ: the +70 ms and +200 ms steps exceed "
            "the 50 ms watchdog; the +30 ms step does not, and the step down loses nothing "
            "(order kept: the queued commands arrive at once)",
            "no step left the slave without commands beyond the watchdog timeout",
        ),
        "clock_jump": (
            "",
            "control, watchdog and the link's deadlines run on the monotonic clock; the "
            "wall clock only stamps messages and rows (a hold with commands still arriving "
            "would count as unexplained)",
        ),
    }[fault]
    steps_s = [0.0, *(d for _, d in cfg.delay_steps_s)]
    by_design = {
        "link_flapping": True,
        "burst_loss": None,  # random: needed if a burst outlasted the watchdog
        "delay_steps": any(
            b - a > limits.watchdog_timeout_s for a, b in zip(steps_s, steps_s[1:], strict=False)
        ),
        "clock_jump": False,
    }[fault]
    verdict = _judge_gaps(
        fault, injected, slave, t0, t1, limits, data, hold_why=why[0], no_hold_why=why[1],
        hold_needed=by_design,
    )
    verdict.extra["window_slack_ms"] = round(1e3 * slack_s, 1)
    verdict.extra["master_link_down_ms"] = _master_down(session, masters, limits)
    verdict.extra["slave_loop"] = _loop(slave_run)
    verdict.extra["master_loop"] = _loop(*(session.result(m) for m in masters))
    stats = slave_run.stats or {}
    link = stats.get("link", {})
    verdict.extra["slave_link"] = {
        "accepted": link.get("accepted"),
        "dropped": link.get("dropped"),
        "late": link.get("late"),
        "delay_max_ms": link.get("wall_delay_ms", {}).get("max_ms"),
    }
    # What each side's impairment withheld (outages, bursts): counted in its own ticks, so
    # exact whatever the host's load did to the timing.
    master_stats = session.result(masters[0]).stats or {}
    verdict.extra["sent_lost"] = {
        "commands": master_stats.get("link", {}).get("sent_lost"),
        "feedback": link.get("sent_lost"),
    }
    if fault == "delay_steps":
        verdict.events = _delay_step_events(verdict.events, cfg, origin_s, slack_s)
    if fault == "clock_jump":
        wall_steps = np.diff(slave["wall_time_s"])
        verdict.extra["wall_clock_steps_seen_s"] = [
            round(float(s), 3) for s in wall_steps[np.abs(wall_steps) > 1.0]
        ]
    return verdict, session


def _delay_step_events(
    gaps: list[dict[str, Any]], cfg: FaultsConfig, origin_s: float, slack_s: float
) -> list[dict[str, Any]]:
    """Per delay step: the gap it left in the slave's commands, and whether it held.

    A step's gap begins when the last command sent before it arrives, ``previous delay``
    after the step, give or take the loops' lateness (``slack_s``).
    """
    events = []
    previous_s = 0.0
    for at_s, delay_s in cfg.delay_steps_s:
        t = origin_s + at_s + previous_s
        near = [g for g in gaps if abs(g["at_s"] - t) <= max(0.02, slack_s)]
        gap = max(near, key=lambda g: g["gap_ms"]) if near else None
        events.append(
            {
                "at_s": at_s,
                "from_ms": round(1e3 * previous_s, 1),
                "to_ms": round(1e3 * delay_s, 1),
                "expected_gap_ms": round(1e3 * max(delay_s - previous_s, 0.0), 1),
                "gap_ms": None if gap is None else gap["gap_ms"],
                "hold_needed": False if gap is None else gap["hold_needed"],
                "time_to_hold_ms": None if gap is None else gap["time_to_hold_ms"],
            }
        )
        previous_s = delay_s
    return events


def _master_crash(
    work: Path, cfg: FaultsConfig, limits: fa.Limits, opened: list[_LiveSession]
) -> tuple[_Verdict, _LiveSession]:
    session = _LiveSession(work, "master_crash", cfg)
    opened.append(session)
    slave = session.start_slave("slave")
    session.wait_for(lambda m: True, "the slave's first feedback")
    first = session.start_master("master1", trial=0)
    hit = session.wait_past_trigger()
    before = session.finished_episodes()
    first.kill()
    session.wait_for(_held, "the slave's safe hold")
    second = session.start_master("master2", trial=0)  # restarted at once, as a supervisor would
    session.finish_master(second)
    session.stop_slave(slave)
    run = session.result("slave")
    signals = _require(run)
    data = _check_dataset(session, before, [run])
    verdict = _judge_gaps(
        "master_crash",
        f"SIGKILL of the master with the drawer at {1e3 * hit.drawer_position_m:.0f} mm, a new "
        "master started at once (same participant and trial: it resumes)",
        signals,
        hit.sender_time_s - 0.01,
        None,
        limits,
        data,
        hold_why="the commands stop: none comes for longer than the watchdog timeout",
        no_hold_why="",
        hold_needed=True,
        only_first=True,  # later gaps: the second master's normal end
    )
    verdict.extra["slave_loop"] = _loop(run)
    verdict.extra["master_loop"] = _loop(session.result("master2"))
    verdict.extra["master_link_down_ms"] = _master_down(session, ["master2"], limits)
    return verdict, session


def _router_restart(
    work: Path, cfg: FaultsConfig, limits: fa.Limits, opened: list[_LiveSession]
) -> tuple[_Verdict, _LiveSession]:
    session = _LiveSession(work, "router_restart", cfg, router=True)
    opened.append(session)
    router = session.start_router("router1")
    slave = session.start_slave("slave")
    session.wait_for(lambda m: True, "the slave's first feedback")
    master = session.start_master("master", trial=0)
    hit = session.wait_past_trigger()
    t_kill = time.monotonic()
    router.kill()
    time.sleep(cfg.router_down_s)  # the router's down time: the fault itself, not a wait
    session.start_router("router2")
    session.wait_for(lambda m: not _held(m) and m.sender_time_s > hit.sender_time_s + 0.1,
                     "the slave engaged again after the router restart")
    back_s = time.monotonic() - t_kill
    session.finish_master(master)
    session.stop_slave(slave)
    run = session.result("slave")
    signals = _require(run)
    data = _check_dataset(session, {}, [run])
    verdict = _judge_gaps(
        "router_restart",
        f"SIGKILL of the Zenoh router both sides join as clients, with the drawer at "
        f"{1e3 * hit.drawer_position_m:.0f} mm; a new router on the same port "
        f"{1e3 * cfg.router_down_s:.0f} ms later",
        signals,
        hit.sender_time_s - 0.01,
        None,
        limits,
        data,
        hold_why="no command crosses while the router is down and the clients reconnect",
        no_hold_why="",
        hold_needed=True,
        only_first=True,  # later gaps: the master's normal end
    )
    verdict.extra["slave_loop"] = _loop(run)
    verdict.extra["master_loop"] = _loop(session.result("master"))
    verdict.extra["master_link_down_ms"] = _master_down(session, ["master"], limits)
    verdict.extra["engaged_again_after_wall_s"] = round(back_s, 3)
    return verdict, session


def _slave_crash(
    work: Path, cfg: FaultsConfig, limits: fa.Limits, opened: list[_LiveSession]
) -> tuple[_Verdict, _LiveSession]:
    session = _LiveSession(work, "slave_crash", cfg)
    opened.append(session)
    # A finished demonstration in the dataset first (recorded by a slave of its own: a fresh
    # slave process, like each trial of `telerehab record --clock realtime`, closes the drawer).
    slave0 = session.start_slave("slave0")
    up0 = session.wait_for(lambda m: True, "the first slave's feedback")
    first = session.start_master("masterA", trial=0)
    session.finish_master(first)
    session.stop_slave(slave0)
    slave1 = session.start_slave("slave1")
    up1 = session.wait_for(lambda m: m.epoch != up0.epoch, "the second slave's feedback")
    master = session.start_master("masterB", trial=1)
    hit = session.wait_past_trigger(lambda m: m.epoch == up1.epoch)
    before = session.finished_episodes()
    seen = session.watch.poll()  # the slave's time just before the kill
    slave1.kill()
    last_seen_s = seen.sender_time_s if seen is not None else hit.sender_time_s
    t_kill = time.monotonic()
    slave2 = session.start_slave("slave2")  # restarted at once, as a supervisor would
    session.wait_for(
        lambda m: m.epoch not in (up0.epoch, up1.epoch) and not _held(m),
        "the restarted slave engaged by the reconnecting master",
    )
    back_s = time.monotonic() - t_kill
    session.finish_master(master)
    # The reconnected master kept its mapping, so the motion lost in the crash is not given
    # back; the therapist then repeats the trial on a restarted master, which resumes where
    # the drawer is (the session goes on) and opens it fully.
    again = session.start_master("masterC", trial=1)
    session.finish_master(again)
    session.stop_slave(slave2)
    runs = [session.result("slave0"), session.result("slave2")]
    data = _check_dataset(session, before, runs)
    dataset = Dataset.open(session.dataset)
    interrupted = [i for i in dataset.episodes() if i.episode_id not in before][:1]
    killed_rows: dict[str, F64] | None = None
    if interrupted:
        info = interrupted[0]
        data.interrupted = {
            "episode_id": info.episode_id,
            "status": info.status,
            "rows": info.rows,
            "reason": info.reason,
            "last_row_s": info.last_time_s,
            "slave_time_at_kill_s": round(last_seen_s, 3),
            "lost_s": None
            if info.last_time_s is None
            else round(max(last_seen_s - info.last_time_s, 0.0), 3),
        }
        if info.status in ("complete", "recovered"):
            killed_rows = dict(dataset.load(info.episode_id).signals)
        if info.status not in ("recovered", "incomplete"):
            data.problems.append(f"the interrupted episode {info.episode_id} is {info.status}")
    restarted = _require(runs[1])
    recovery = fa.recovery_after(restarted, 0, limits)
    window_sets: list[tuple[fa.Signals, slice]] = []
    if killed_rows is not None:
        window_sets.append((killed_rows, fa.rows_between(killed_rows, hit.sender_time_s, 1e9)))
    settle_s = (recovery.engaged_at_s or 0.0) + SETTLE_S
    window_sets.append((restarted, fa.rows_between(restarted, 0.0, settle_s)))
    window = [fa.peaks(s, rows) for s, rows in window_sets]
    everything: list[fa.Signals] = [_require(runs[0]), restarted]
    if killed_rows is not None:
        everything.append(killed_rows)
    verdict = _Verdict(
        fault="slave_crash",
        injected=f"SIGKILL of the recording slave with the drawer at "
        f"{1e3 * hit.drawer_position_m:.0f} mm in the second demonstration; a new slave "
        "started at once on the same dataset; the master keeps running and reconnects, then "
        "a restarted master repeats the trial (it resumes where the drawer is)",
        hold_needed=False,
        hold_why="the process that drives the robot is gone (in simulation nothing moves; a "
        "real drive's own brake must act); the restarted slave starts in safe hold and engages "
        "only a live command stream",
        needed_gaps=[],
        window_peaks=(max(f for f, _ in window), max(v for _, v in window)),
        session_peaks=_session_peaks(everything),
        recovery=recovery,
        unexplained_holds=sum(fa.unexplained_holds(s, limits) for s in everything),
        data=data,
    )
    verdict.extra["master_link_down_ms"] = _master_down(session, ["masterB"], limits)
    verdict.extra["slave_loop"] = _loop(*runs)
    verdict.extra["master_loop"] = _loop(session.result("masterB"), session.result("masterC"))
    verdict.extra["engaged_again_after_wall_s"] = round(back_s, 3)
    return verdict, session


_Runner = Callable[
    [Path, FaultsConfig, fa.Limits, list[_LiveSession]], tuple[_Verdict, _LiveSession]
]
"""A fault's procedure: it appends its session to the list first, so that whatever happens
the caller can stop its processes."""


def _runner(fault: FaultName) -> _Runner:
    if fault == "master_crash":
        return _master_crash
    if fault == "slave_crash":
        return _slave_crash
    if fault == "router_restart":
        return _router_restart
    which: ScheduledFault = fault

    def scheduled(
        work: Path, cfg: FaultsConfig, limits: fa.Limits, opened: list[_LiveSession]
    ) -> tuple[_Verdict, _LiveSession]:
        return _scheduled(which, work, cfg, limits, opened)

    return scheduled


def run_fault(fault: FaultName, work: Path, cfg: FaultsConfig) -> dict[str, Any]:
    """Run one fault against a live session; its report row (never raises for a failed run).

    Args:
        fault: which fault.
        work: its folder (configs, logs, signals, dataset).
        cfg: the experiment's settings.

    Returns:
        The row: ``fault``, ``time_to_hold_ms``, ``hold_needed``, ``peak_force_n``,
        ``peak_speed_m_s``, ``recovered``, ``episodes_lost``, ``passed`` and the evidence.
    """
    limits = _limits(cfg)
    t0 = time.perf_counter()
    opened: list[_LiveSession] = []
    try:
        verdict, session = _runner(fault)(work, cfg, limits, opened)
        row = verdict.row(limits, time.perf_counter() - t0, session.logged())
        row["recording_flag_seen"] = session.watch.recording_seen
        _figure(work.parent / "figures" / f"{fault}.png", fault, session, row)
        return row
    except (TelerehabError, OSError, subprocess.SubprocessError) as exc:
        _LOG.error("fault %s: %s", fault, exc)
        return {
            "fault": fault,
            "hold_needed": None,
            "time_to_hold_ms": None,
            "peak_force_n": None,
            "peak_speed_m_s": None,
            "recovered": False,
            "episodes_lost": None,
            "passed": False,
            "failures": [f"the run failed: {exc}"],
            "wall_s": round(time.perf_counter() - t0, 1),
        }
    finally:
        for session in opened:  # whatever happened: no process of this fault outlives it
            session.close()


def run_faults(
    out: Path, cfg: FaultsConfig, *, progress: Callable[[str], None] | None = None
) -> dict[str, Any]:
    """Run every fault of ``cfg``; write ``report.json``, ``report.md`` and the figures.

    Args:
        out: the run folder (one sub-folder per fault with its configs, logs and dataset).
        cfg: which faults and their settings.
        progress: called after each fault with a short description.

    Returns:
        The report as written (``rows``: one per fault; ``all_passed``).
    """
    out.mkdir(parents=True, exist_ok=True)
    (out / "figures").mkdir(exist_ok=True)
    limits = _limits(cfg)
    rows = []
    t0 = time.perf_counter()
    for fault in cfg.faults:
        row = run_fault(fault, out / fault, cfg)
        rows.append(row)
        if progress is not None:
            progress(f"{fault}: {'passed' if row['passed'] else 'FAILED'}")
    report = {
        "experiment": "faults",
        "seed": cfg.seed,
        "config": {
            "faults": list(cfg.faults),
            "participant": cfg.participant,
            "trial_s": cfg.trial_s,
            "trigger_drawer_m": cfg.trigger_drawer_m,
            "outages_s": [list(w) for w in cfg.outages_s()],
            "delay_steps_s": [list(s) for s in cfg.delay_steps_s],
            "burst_p_good_to_bad": cfg.burst_p_good_to_bad,
            "burst_p_bad_to_good": cfg.burst_p_bad_to_good,
            "clock_jumps_s": [list(s) for s in cfg.clock_jumps_s],
            "router_down_s": cfg.router_down_s,
        },
        "limits": {
            "watchdog_timeout_ms": _ms(limits.watchdog_timeout_s),
            "hold_deadline_ms": _ms(limits.hold_deadline_s),
            "hold_margin_ticks": limits.margin_ticks,
            "max_force_n": limits.max_force_n,
            "max_speed_m_s": limits.max_speed_m_s,
        },
        "clock": (
            "real time: both processes tick at 1 kHz on their monotonic clocks; fault times are "
            "session time (seconds since a side first heard from its peer) or events (the "
            "drawer's opening in the feedback); kills, restarts and the router's down time are "
            "wall-clock; time_to_hold_ms is counted in the slave's ticks, "
            "time_to_hold_wall_ms on the measured wall time of those ticks"
        ),
        "rows": rows,
        "all_passed": all(r["passed"] for r in rows),
        "wall_s": round(time.perf_counter() - t0, 1),
    }
    return write_report(out, report, report_markdown(report))


def _cell(value: Any, fmt: str = "{}") -> str:
    if value is None:
        return "–"
    if isinstance(value, bool):
        return "yes" if value else "no"
    return fmt.format(value)


def report_markdown(report: dict[str, Any]) -> str:
    """The tables a person reads."""
    limits = report["limits"]
    lines = [
        f"# Faults against a live TMKT session (seed {report['seed']})",
        "",
        f"Watchdog {limits['watchdog_timeout_ms']:g} ms (a hold passes within "
        f"{limits['hold_deadline_ms']:g} ms: {limits['hold_margin_ticks']} ticks of margin); "
        f"force limit {limits['max_force_n']:g} N, speed limit {limits['max_speed_m_s']:g} m/s. "
        + report["clock"] + ".",
        "",
        "| fault | hold needed | time to hold [ms] (wall) | peak force [N] (run) | "
        "peak speed [m/s] (run) | recovered | drawer opened | episodes lost | passed |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in report["rows"]:
        hold = _cell(r.get("time_to_hold_ms"), "{:.0f}")
        if r.get("time_to_hold_wall_ms") is not None:
            hold += f" ({r['time_to_hold_wall_ms']:.1f})"
        force = _cell(r.get("peak_force_n"), "{:.1f}")
        if r.get("session_peak_force_n") is not None:
            force += f" ({r['session_peak_force_n']:.1f})"
        speed = _cell(r.get("peak_speed_m_s"), "{:.3f}")
        if r.get("session_peak_speed_m_s") is not None:
            speed += f" ({r['session_peak_speed_m_s']:.3f})"
        lines.append(
            f"| {r['fault']} | {_cell(r.get('hold_needed'))} | {hold} | {force} | {speed} | "
            f"{_cell(r.get('recovered'))} | {_cell(r.get('demonstration_finished'))} | "
            f"{_cell(r.get('episodes_lost'))} | "
            f"{'PASS' if r['passed'] else 'FAIL'} |"
        )
    lines.append("")
    for r in report["rows"]:
        lines += [f"## {r['fault']}", ""]
        if r.get("injected"):
            lines.append(f"- injected: {r['injected']}")
        if r.get("hold_why"):
            lines.append(f"- hold {'needed' if r.get('hold_needed') else 'not needed'}: "
                         f"{r['hold_why']}")
        if r.get("recovery"):
            rec = r["recovery"]
            lines.append(
                f"- recovery (slave time): following the master at {_cell(rec['engaged_at_s'])} "
                "s, largest reference step "
                f"{rec['max_ref_step_mm']} mm/tick, drawer {rec['drawer_at_engage_mm']} → "
                f"{rec['drawer_max_after_mm']} mm"
            )
        if r.get("master_link_down_ms") is not None:
            lines.append(f"- master showed the link down (renders no force) after "
                         f"{r['master_link_down_ms']} ms")
        if r.get("episodes") is not None:
            eps = ", ".join(f"{e['episode_id']} {e['status']} ({e['rows']} rows)"
                            for e in r["episodes"])
            lines.append(f"- episodes: {eps}; verified against the slave's signals: "
                         f"{r.get('episodes_verified_against_signals')}")
        if r.get("interrupted_episode"):
            i = r["interrupted_episode"]
            lines.append(f"- interrupted episode {i['episode_id']}: {i['status']}, "
                         f"{i['rows']} rows, lost {_cell(i['lost_s'])} s before the kill")
        holds = [e for e in r.get("events", []) if e.get("hold_needed")]
        if holds:
            lines.append("- holds: " + ", ".join(
                f"{_cell(e.get('gap_ms'), '{:.0f}')} ms gap → hold after "
                f"{_cell(e.get('time_to_hold_ms'), '{:.0f}')} ms" for e in holds))
        loops = [(side, r.get(f"{side}_loop")) for side in ("slave", "master")]
        shown = [
            f"{side} on time {lp['on_time_pct']} %, max {lp['max_late_ms']} ms late, "
            f"{lp['overruns']} overruns"
            for side, lp in loops
            if lp
        ]
        if shown:
            lines.append("- loops: " + "; ".join(shown))
        if r.get("logged"):
            lines.append("- logged: " + ", ".join(f"{k} {v}" for k, v in r["logged"].items()))
        if r.get("failures"):
            lines.append("- **failed**: " + "; ".join(r["failures"]))
        lines.append(f"- wall time {r.get('wall_s')} s")
        lines.append("")
    lines.append(f"Total wall time {report['wall_s']} s.")
    return "\n".join(lines) + "\n"


def _figure(path: Path, fault: FaultName, session: _LiveSession, row: dict[str, Any]) -> None:
    """The slave's drawer, reference speed, force and hold over the run (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = [session.result(label) for label in session.runs if label.startswith("slave")]
    shown = [r for r in runs if r.signals is not None]
    if not shown:
        return
    fig, axes = plt.subplots(len(shown), 1, figsize=(9, 3.2 * len(shown)), squeeze=False)
    for ax, run in zip(axes[:, 0], shown, strict=True):
        s = run.signals
        assert s is not None
        t = s["time_s"]
        ax.plot(t, 1e3 * s["drawer_m"], label="drawer [mm]")
        ax.plot(t, 1e3 * s["sd_m_s"], label="grip speed [mm/s]", lw=0.7)
        ax.plot(t, s["force_n"], label="force [N]", lw=0.7)
        ax.fill_between(t, 0, 250, where=s["hold"] == 1.0, color="grey", alpha=0.25,
                        label="safe hold")
        ax.set_xlabel("slave sim time [s]")
        ax.set_title(f"{fault}: {run.label}")
        ax.legend(loc="upper left", fontsize=7)
    fig.suptitle(f"{fault}: {'passed' if row['passed'] else 'FAILED'}")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def parse_faults(text: str | None) -> tuple[FaultName, ...]:
    """``--only`` as fault names (None or empty: every fault).

    Raises:
        ConfigError: a name is unknown (the message lists the available ones).
    """
    if not text:
        return FAULTS
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    bad = [n for n in names if n not in FAULTS]
    if bad:
        raise ConfigError(f"--only {text!r}: unknown fault {bad[0]!r}; available: "
                          f"{', '.join(FAULTS)}")
    return tuple(f for f in FAULTS if f in names)
