"""``telerehab bench link``: real-time timing, lockstep speed and the link's cost over bare Zenoh.

Every figure is measured in this run, with its baseline beside it:

- real time: master and slave as two processes over Zenoh TCP on loopback at 1 kHz for
  ``rt_duration_s``; the share of ticks that started within 0.5 ms of their deadline on each side
  and the p99 lateness; then the same run with both sides streaming to Rerun files
  (``--rerun save=``), the ``rerun_*`` figures;
- lockstep: simulated seconds per wall second of the same TMKT trial in one process (in-memory
  link) and across two processes over Zenoh, beside the slave station alone (no link, no master)
  and a bare ``mj_step`` loop of the same scene;
- round trip: the project's link (encode, publish, decode and check on both sides) against a bare
  Zenoh ping-pong of the same payload size between two processes.

CPU placement: the two-process lockstep run gives the slave's control thread a core of its own
and everything else another (``lockstep_zenoh_cpus`` says what was applied; nothing is pinned
with fewer than two usable cores). Why, and what other placements gave: docs/design.md,
"Lockstep over Zenoh".
"""

from __future__ import annotations

import os
import tempfile
import threading
import time
from pathlib import Path
from typing import Any, Final

import mujoco

from telerehab.bench.link_rtt import run_rtt_bench
from telerehab.config.master import MasterConfig
from telerehab.config.slave import SlaveConfig
from telerehab.errors import TelerehabError
from telerehab.harness import Pair, loopback_endpoint, write_pair_configs
from telerehab.robot.station import SlaveStation
from telerehab.session import run_pair
from telerehab.teleoperator.build import build_operator

_PIN_PERIOD_S: Final = 0.05
"""How often the CPU placement is reapplied to the sides' threads (new ones included) [s]."""


def _placement_cpus() -> tuple[int, int] | None:
    """(the slave loop's core, everyone else's core), or None where pinning is not possible."""
    if not hasattr(os, "sched_setaffinity"):
        return None
    cpus = sorted(os.sched_getaffinity(0))
    if len(cpus) < 2:
        return None
    return cpus[-1], cpus[0]


class _SlaveLoopIsolation:
    """Keeps the slave's control thread alone on one core and every other thread on another.

    A thread re-applies the placement every ``_PIN_PERIOD_S`` to every thread of both sides,
    so Zenoh's threads, created when a side opens its session (and inheriting the affinity of
    the thread that creates them), end up on the shared core too. The control loop runs in the
    process's main thread, whose thread id is the process id.

    Args:
        sides: (process id, role) of the two processes.
        loop_cpu: the slave control thread's core.
        other_cpu: the core of every other thread.
    """

    def __init__(self, sides: list[tuple[int, str]], loop_cpu: int, other_cpu: int) -> None:
        self._sides = sides
        self._loop_cpu, self._other_cpu = loop_cpu, other_cpu
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="bench-pin", daemon=True)
        self._thread.start()

    def close(self) -> None:
        """Stop re-applying the placement."""
        self._stop.set()
        self._thread.join()

    def _run(self) -> None:
        while not self._stop.wait(_PIN_PERIOD_S):
            for pid, role in self._sides:
                try:
                    tids = [int(tid) for tid in os.listdir(f"/proc/{pid}/task")]
                except OSError:  # the process has exited
                    continue
                for tid in tids:
                    cpu = self._loop_cpu if role == "slave" and tid == pid else self._other_cpu
                    try:
                        os.sched_setaffinity(tid, {cpu})
                    except OSError:  # the thread has just exited
                        pass


def _two_processes(
    clock: str,
    duration_s: float,
    folder: Path,
    extra: tuple[str, ...] = (),
    name: str = "",
    isolate_slave_loop: tuple[int, int] | None = None,
    low_latency: bool | None = None,
) -> dict[str, dict[str, Any]]:
    """Run master and slave as two processes; return their statistics files.

    ``extra`` is added to both command lines (e.g. ``--rerun save=...``); ``name`` names the
    run's output folder (default: the clock); ``isolate_slave_loop`` = (loop core, other core)
    pins the slave's control thread alone on the first (docs/design.md, "Lockstep over Zenoh");
    ``low_latency`` sets Zenoh's low-latency transport on both sides (None: on in lockstep).
    """
    endpoint = loopback_endpoint()
    # Lockstep runs on Zenoh's low-latency transport, as one deploys a lockstep experiment
    # across processes (docs/design.md, "Lockstep over Zenoh"); the real-time runs keep Zenoh's
    # default.
    if low_latency is None:
        low_latency = clock == "lockstep"
    network = {"link": {"network": {"low_latency": True}}} if low_latency else {}
    run = folder / (name or clock)
    configs = write_pair_configs(
        run, f"bench-{clock}-{endpoint.rsplit(':', 1)[1]}", listen=[endpoint],
        connect=[endpoint], slave=network, master=network,
    )
    common = ["--clock", clock, *extra]
    slave_s = duration_s + (3.0 if clock == "realtime" else 0.0)
    timeout_s = duration_s * 20 + 120
    with Pair(run, configs) as pair:
        slave = pair.start("slave", ["--duration-s", str(slave_s), *common], out=run)
        master = pair.start("master", ["--duration-s", str(duration_s), *common], out=run)
        isolation = (
            None
            if isolate_slave_loop is None
            else _SlaveLoopIsolation(
                [(slave.pid, "slave"), (master.pid, "master")], *isolate_slave_loop
            )
        )
        try:
            for side in (master, slave):
                code = side.wait(timeout_s)
                if code != 0:
                    raise TelerehabError(
                        f"bench link: a side failed ({code}):\n{side.log_text()}"
                    )
        finally:
            if isolation is not None:
                isolation.close()
        return {"master": master.stats(), "slave": slave.stats()}


def _station_alone_rtf(duration_s: float) -> tuple[float, float]:
    """(slave station alone, bare mj_step) simulated seconds per wall second."""
    station = SlaveStation(SlaveConfig())
    station.hold(False)
    n = round(duration_s / station.dt_s)
    start = time.perf_counter()
    for _ in range(n):
        station.tick(velocity_cmd_m_s=0.0)
    station_rtf = duration_s / (time.perf_counter() - start)
    model, data = station.sim.model, station.sim.data
    start = time.perf_counter()
    for _ in range(n):
        mujoco.mj_step(model, data)
    return station_rtf, duration_s / (time.perf_counter() - start)


def run_link_bench(
    *, rt_duration_s: float = 30.0, lockstep_duration_s: float = 10.0, rtt_samples: int = 2000
) -> dict[str, Any]:
    """Measure everything listed in the module docstring.

    Args:
        rt_duration_s: length of the real-time run [s].
        lockstep_duration_s: simulated length of each lockstep run [s].
        rtt_samples: round trips per path (raw and link).

    Returns:
        The figures; the keys the issue names are ``rt_on_time_pct_master``,
        ``rt_on_time_pct_slave``, ``rt_p99_late_ms``, ``lockstep_inproc_rtf``,
        ``lockstep_zenoh_rtf`` and ``rtt_ratio_vs_raw_zenoh``; with Rerun saving to a file on
        both sides, ``rerun_on_time_pct_master`` and ``rerun_on_time_pct_slave``.
    """
    result: dict[str, Any] = {}
    mcfg = MasterConfig()
    pair = run_pair(mcfg, SlaveConfig(), build_operator(mcfg), lockstep_duration_s, "lockstep")
    result["lockstep_inproc_rtf"] = pair.timing.realtime_factor
    station_rtf, step_rtf = _station_alone_rtf(min(lockstep_duration_s, 5.0))
    result["baseline_station_alone_rtf"] = station_rtf
    result["baseline_bare_mj_step_rtf"] = step_rtf
    with tempfile.TemporaryDirectory(prefix="telerehab-bench-") as tmp:
        folder = Path(tmp)
        cpus = _placement_cpus()
        lockstep = _two_processes(
            "lockstep", lockstep_duration_s, folder, isolate_slave_loop=cpus
        )
        result["lockstep_zenoh_cpus"] = (
            None
            if cpus is None
            else f"slave control thread on cpu {cpus[0]}; master and Zenoh threads on cpu {cpus[1]}"
        )
        result["lockstep_zenoh_rtf"] = min(
            lockstep[role]["timing"]["realtime_factor"] for role in ("master", "slave")
        )
        result["lockstep_zenoh_wait_s"] = {
            role: lockstep[role]["sections"]["link_in_s"] for role in ("master", "slave")
        }
        # The same run on Zenoh's default transport, for comparison (not a target key).
        default_transport = _two_processes(
            "lockstep", lockstep_duration_s, folder, name="lockstep-default-transport",
            isolate_slave_loop=cpus, low_latency=False,
        )
        result["lockstep_zenoh_default_transport_rtf"] = min(
            default_transport[role]["timing"]["realtime_factor"] for role in ("master", "slave")
        )
        realtime = _two_processes("realtime", rt_duration_s, folder)
        # The same real-time run with both sides streaming to Rerun files (the relay thread in
        # each control process, the logging in a worker process per side).
        rerun = ("--rerun", f"save={folder}/rrd/{{role}}.rrd")
        with_rerun = _two_processes("realtime", rt_duration_s, folder, rerun, "realtime-rerun")
        rrd_bytes = {role: (folder / "rrd" / f"{role}.rrd").stat().st_size
                     for role in ("master", "slave")}
    for role in ("master", "slave"):
        timing = realtime[role]["timing"]
        result[f"rt_on_time_pct_{role}"] = timing["on_time_pct"]
        result[f"rt_p99_late_ms_{role}"] = timing["p99_late_ms"]
        result[f"rt_overruns_{role}"] = timing["overruns"]
        result[f"rt_ticks_{role}"] = timing["ticks"]
    result["rt_p99_late_ms"] = max(result["rt_p99_late_ms_master"], result["rt_p99_late_ms_slave"])
    for role in ("master", "slave"):
        timing = with_rerun[role]["timing"]
        result[f"rerun_on_time_pct_{role}"] = timing["on_time_pct"]
        result[f"rerun_p99_late_ms_{role}"] = timing["p99_late_ms"]
        result[f"rerun_overruns_{role}"] = timing["overruns"]
        result[f"rerun_rrd_mb_{role}"] = rrd_bytes[role] / 1e6
    result["rt_one_way_delay_p50_ms"] = realtime["slave"]["link"]["wall_delay_ms"]["p50_ms"]
    rtt = run_rtt_bench(n_samples=rtt_samples)
    result.update({key if key.startswith("rtt") else f"rtt_{key}": v for key, v in rtt.items()})
    result["targets"] = {
        "rt_on_time_pct >= 99.5": min(result["rt_on_time_pct_master"],
                                      result["rt_on_time_pct_slave"]) >= 99.5,
        "rerun_on_time_pct >= 99.5": min(result["rerun_on_time_pct_master"],
                                         result["rerun_on_time_pct_slave"]) >= 99.5,
        "lockstep_inproc_rtf >= 10": result["lockstep_inproc_rtf"] >= 10.0,
        "lockstep_zenoh_rtf >= 5": result["lockstep_zenoh_rtf"] >= 5.0,
        "rtt_ratio_vs_raw_zenoh <= 1.5": result["rtt_ratio_vs_raw_zenoh"] <= 1.5,
    }
    return result
