"""The faults' procedures: each starts its live session, injects the fault, collects results.

Scheduled faults (link flapping, burst loss, delay steps, clock jumps) are written into the
sides' configs; event-driven ones (master crash, router restart, slave crash) fire when the
drawer passes the trigger in the slave's feedback. Each procedure returns its verdict and its
session (for the report's figure). See ``docs/faults.md``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from telerehab.data import Dataset
from telerehab.experiments.faults import verdict as vd
from telerehab.experiments.faults.dataset_check import check_dataset
from telerehab.experiments.faults.live import LiveSession, SideRun, held, recording
from telerehab.experiments.faults.plan import (
    SETTLE_S,
    FaultName,
    FaultRunError,
    FaultsConfig,
    ScheduledFault,
    injection,
)

F64 = NDArray[np.float64]


def session_start_s(slave: vd.Signals) -> float:
    """The slave's session time origin: its first command (sim time [s])."""
    rises = vd.arrivals(slave)
    if not rises.size:
        raise FaultRunError("the slave never received a command")
    return float(slave["time_s"][rises[0]])


def _loop(*runs: SideRun) -> dict[str, Any]:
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


def _require(run: SideRun) -> dict[str, F64]:
    if run.signals is None:
        raise FaultRunError(f"{run.label} saved no signals")
    return run.signals


def _master_down(session: LiveSession, labels: Sequence[str], limits: vd.Limits) -> Any:
    worst: float | None = None
    for label in labels:
        run = session.result(label)
        if run.signals is None:
            continue
        took = vd.master_link_down_s(run.signals, limits.watchdog_timeout_s, limits.dt_s)
        if took is not None:
            worst = took if worst is None else max(worst, took)
    return None if worst is None else (None if math.isinf(worst) else vd.ms(worst))


# -- the faults -------------------------------------------------------------------------------


def _demonstrate(session: LiveSession) -> tuple[SideRun, list[str]]:
    """One demonstration with the fault in the configs; the slave's results."""
    slave = session.start_slave("slave")
    session.wait_for(lambda m: True, "the slave's first feedback")
    master = session.start_master("master", trial=0)
    session.wait_for(lambda m: recording(m), "the slave recording the master")
    session.finish_master(master)
    session.stop_slave(slave)
    return session.result("slave"), ["master"]


def _scheduled(
    fault: ScheduledFault,
    work: Path,
    cfg: FaultsConfig,
    limits: vd.Limits,
    opened: list[LiveSession],
) -> tuple[vd.Verdict, LiveSession]:
    """link_flapping, burst_loss, delay_steps, clock_jump: the fault is in the configs."""
    inj = injection(fault, cfg)
    injected, t_from, t_to = inj.injected, inj.t_from_s, inj.t_to_s
    session = LiveSession(
        work, fault, cfg, impairment=inj.impairment, slave_clock=inj.slave_clock
    )
    opened.append(session)
    slave_run, masters = _demonstrate(session)
    slave = _require(slave_run)
    data = check_dataset(session.dataset, {}, [slave_run])
    origin_s = session_start_s(slave)
    # Each side runs its schedule on its own loop clock: a loop that fell behind (a loaded
    # host) acts later in the other's time, by up to its lateness.
    slack_s = 0.05 + 1e-3 * max(
        (r.stats or {}).get("timing", {}).get("max_late_ms", 0.0)
        for r in (slave_run, *(session.result(m) for m in masters))
    )
    t0 = origin_s + t_from - slack_s
    last_command_s = float(slave["time_s"][vd.arrivals(slave)[-1]])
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
    verdict = vd.judge_gaps(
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
    work: Path, cfg: FaultsConfig, limits: vd.Limits, opened: list[LiveSession]
) -> tuple[vd.Verdict, LiveSession]:
    session = LiveSession(work, "master_crash", cfg)
    opened.append(session)
    slave = session.start_slave("slave")
    session.wait_for(lambda m: True, "the slave's first feedback")
    first = session.start_master("master1", trial=0)
    hit = session.wait_past_trigger()
    before = session.finished_episodes()
    first.kill()
    session.wait_for(held, "the slave's safe hold")
    second = session.start_master("master2", trial=0)  # restarted at once, as a supervisor would
    session.finish_master(second)
    session.stop_slave(slave)
    run = session.result("slave")
    signals = _require(run)
    data = check_dataset(session.dataset, before, [run])
    verdict = vd.judge_gaps(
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
    work: Path, cfg: FaultsConfig, limits: vd.Limits, opened: list[LiveSession]
) -> tuple[vd.Verdict, LiveSession]:
    session = LiveSession(work, "router_restart", cfg, router=True)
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
    session.wait_for(lambda m: not held(m) and m.sender_time_s > hit.sender_time_s + 0.1,
                     "the slave engaged again after the router restart")
    back_s = time.monotonic() - t_kill
    session.finish_master(master)
    session.stop_slave(slave)
    run = session.result("slave")
    signals = _require(run)
    data = check_dataset(session.dataset, {}, [run])
    verdict = vd.judge_gaps(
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
    work: Path, cfg: FaultsConfig, limits: vd.Limits, opened: list[LiveSession]
) -> tuple[vd.Verdict, LiveSession]:
    session = LiveSession(work, "slave_crash", cfg)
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
        lambda m: m.epoch not in (up0.epoch, up1.epoch) and not held(m),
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
    data = check_dataset(session.dataset, before, runs)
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
    recovery = vd.recovery_after(restarted, 0, limits)
    window_sets: list[tuple[vd.Signals, slice]] = []
    if killed_rows is not None:
        window_sets.append((killed_rows, vd.rows_between(killed_rows, hit.sender_time_s, 1e9)))
    settle_s = (recovery.engaged_at_s or 0.0) + SETTLE_S
    window_sets.append((restarted, vd.rows_between(restarted, 0.0, settle_s)))
    window = [vd.peaks(s, rows) for s, rows in window_sets]
    everything: list[vd.Signals] = [_require(runs[0]), restarted]
    if killed_rows is not None:
        everything.append(killed_rows)
    verdict = vd.Verdict(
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
        session_peaks=vd.session_peaks(everything),
        recovery=recovery,
        unexplained_holds=sum(vd.unexplained_holds(s, limits) for s in everything),
        data=data,
    )
    verdict.extra["master_link_down_ms"] = _master_down(session, ["masterB"], limits)
    verdict.extra["slave_loop"] = _loop(*runs)
    verdict.extra["master_loop"] = _loop(session.result("masterB"), session.result("masterC"))
    verdict.extra["engaged_again_after_wall_s"] = round(back_s, 3)
    return verdict, session


Runner = Callable[
    [Path, FaultsConfig, vd.Limits, list[LiveSession]], tuple[vd.Verdict, LiveSession]
]
"""A fault's procedure: it appends its session to the list first, so that whatever happens
the caller can stop its processes."""


def runner(fault: FaultName) -> Runner:
    """The procedure of ``fault``."""
    if fault == "master_crash":
        return _master_crash
    if fault == "slave_crash":
        return _slave_crash
    if fault == "router_restart":
        return _router_restart
    which: ScheduledFault = fault

    def scheduled(
        work: Path, cfg: FaultsConfig, limits: vd.Limits, opened: list[LiveSession]
    ) -> tuple[vd.Verdict, LiveSession]:
        return _scheduled(which, work, cfg, limits, opened)

    return scheduled
