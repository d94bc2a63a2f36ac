"""Demonstration sessions: simulated participants giving RMKT and TMKT trials as episodes."""

from __future__ import annotations

import dataclasses
import logging
import math
import signal
import tempfile
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final, Literal

import numpy as np

from telerehab.config.dump import config_json
from telerehab.config.master import MasterConfig
from telerehab.config.slave import PatientConfig, SlaveConfig
from telerehab.data import Dataset, EpisodeInfo, EpisodeMeta
from telerehab.data.recorder import EpisodeRecorder
from telerehab.errors import ConfigError, TransportError
from telerehab.experiments.parallel import check_jobs, run_units
from telerehab.harness import Pair, SideTimeoutError
from telerehab.robot.columns import SLAVE_COLUMNS, STATION_COLUMNS
from telerehab.robot.side import SlaveSide
from telerehab.robot.station import SlaveStation
from telerehab.session import run_pair
from telerehab.teleoperator.build import build_therapist
from telerehab.teleoperator.operators.base import Operator, OperatorView
from telerehab.teleoperator.operators.reference import ReferenceTrajectory
from telerehab.teleoperator.operators.therapist import SimulatedTherapist
from telerehab.teleoperator.side import MASTER_COLUMNS, MasterSide
from telerehab.timing.clock import make_clock
from telerehab.validation import bounded, check_fields

_LOG = logging.getLogger(__name__)

Modality = Literal["rmkt", "tmkt"]
MODALITIES: Final[tuple[Modality, ...]] = ("rmkt", "tmkt")

_TASK_COLUMNS: Final = ("hand_force_n", "reference_m", "reference_m_s", "patient_force_n")
"""Columns both modalities add: the therapist's hand force on whichever handle they hold, the
reference shown to them at their own time, and the simulated patient's spring force."""

RMKT_COLUMNS: Final = (*STATION_COLUMNS, *_TASK_COLUMNS)
"""An RMKT episode's columns: the slave station's applied state per tick, plus the task's."""

_MASTER_KEPT: Final = tuple(c for c in MASTER_COLUMNS if c not in ("tick", "hand_force_n"))
TMKT_COLUMNS: Final = (
    *SLAVE_COLUMNS,
    *_TASK_COLUMNS,
    *(f"master_{c}" for c in _MASTER_KEPT),
)
"""A TMKT episode's columns: the slave's signal table, the task's, then the master's signal
table (same tick) with its names prefixed ``master_``."""

COLUMNS: Final[dict[Modality, tuple[str, ...]]] = {"rmkt": RMKT_COLUMNS, "tmkt": TMKT_COLUMNS}
_CLEAN_STOP: Final = (0, -signal.SIGTERM, 128 + signal.SIGTERM)
"""Exit statuses of a slave stopped by SIGTERM: it saved its signals (or was not yet running)."""


@dataclass(frozen=True, slots=True)
class SessionPlan:
    """Who demonstrates what, and for how long.

    Attributes:
        participants: participant numbers (each has its own parameters and reference).
        trials: trials per participant and modality (>= 1).
        modalities: which modalities, in order.
        trial_duration_s: simulated length of every trial [s]; must cover the references
            (they end by ``start_s + duration_s`` of the therapist config).
    """

    participants: tuple[int, ...] = bounded(dataclasses.MISSING, ge=0)
    trials: int = bounded(dataclasses.MISSING, ge=1)
    modalities: tuple[Modality, ...] = MODALITIES
    trial_duration_s: float = bounded(10.0, ge=1.0, le=600.0)

    def __post_init__(self) -> None:
        check_fields(self)
        for name in ("participants", "modalities"):
            if not getattr(self, name):
                raise ConfigError(f"{name} = (): must name at least one")

    def trial_keys(self) -> list[tuple[int, Modality, int]]:
        """(participant, modality, trial) in recording order."""
        return [
            (p, m, k)
            for p in self.participants
            for m in self.modalities
            for k in range(self.trials)
        ]


def rmkt_config(slave_cfg: SlaveConfig) -> SlaveConfig:
    """The slave config for RMKT: the impedance mode that lets the therapist move the robot."""
    return dataclasses.replace(
        slave_cfg, controller=dataclasses.replace(slave_cfg.controller, mode="rmkt_impedance")
    )


def tmkt_config(slave_cfg: SlaveConfig) -> SlaveConfig:
    """The slave config for TMKT (and imitation): the slave follows a velocity command."""
    return dataclasses.replace(
        slave_cfg, controller=dataclasses.replace(slave_cfg.controller, mode="tmkt")
    )


def run_rmkt_trial(
    slave_cfg: SlaveConfig,
    operator: Operator,
    duration_s: float,
    record: Callable[[tuple[float, ...]], None],
    *,
    realtime: bool = False,
    reference: ReferenceTrajectory | None = None,
    assist: Callable[[float], float] | None = None,
    extra: Callable[[], tuple[float, ...]] | None = None,
) -> int:
    """One RMKT trial: the operator's hand on the slave's handle, seeing the drawer directly.

    Args:
        slave_cfg: the slave config (its controller mode is set to ``rmkt_impedance``).
        operator: who holds the handle (a simulated therapist, or None-like operators that
            push nothing); reset before the trial.
        duration_s: simulated length [s].
        record: called with each tick's row, in :data:`RMKT_COLUMNS` order (then ``extra``).
        realtime: tick against the wall clock (1 kHz) instead of as fast as possible.
        reference: the reference shown to the operator (``reference_*`` columns; NaN if None).
        assist: the robot's own assistive force along the axis from the grip position
            [m] → [N] (seed 002 reproduction; see ``SlaveStation.tick``).
        extra: values appended to each row after the tick (e.g. the operator's phase).

    Returns:
        Ticks run.
    """
    station = SlaveStation(rmkt_config(slave_cfg))
    dt = station.dt_s
    clock = make_clock(
        "realtime" if realtime else "lockstep", dt, slave_cfg.clock.on_time_tolerance_s
    )
    n = round(duration_s / dt)
    axis = station.task.axis_world
    push = np.zeros(3)
    operator.reset()
    x = v = seen = 0.0
    sim = station.sim
    nan = math.nan
    for tick in range(n):
        clock.wait(tick)
        t = tick * dt
        f = operator.hand_force_n(OperatorView(t, x, v, seen))
        np.multiply(axis, f, out=push)
        s = station.tick(
            hand_force_world_n=push, assist_force_n=0.0 if assist is None else assist(x)
        )
        x, v, seen = s.s_m, s.sd_m_s, s.drawer_m
        row = (
            float(tick),
            s.time_s,
            time.time_ns() * 1e-9,
            s.s_m,
            s.sd_m_s,
            s.s_ref_m,
            s.sd_ref_m_s,
            s.force_n,
            s.drawer_m,
            s.error_m,
            s.off_axis_m,
            1.0 if s.limits_active else 0.0,
            f,
            nan if reference is None else reference.position_m(t),
            nan if reference is None else reference.velocity_m_s(t),
            sim.patient_force_n,
        )
        record(row if extra is None else row + extra())
    return n


def run_tmkt_trial(
    master_cfg: MasterConfig,
    slave_cfg: SlaveConfig,
    therapist: SimulatedTherapist,
    duration_s: float,
    record: Callable[[tuple[float, ...]], None],
    *,
    realtime: bool = False,
) -> tuple[MasterSide, SlaveSide]:
    """One TMKT trial: the therapist on the master, the slave following through the link.

    Both sides run in this process on one clock over the in-memory lockstep link (or the
    real-time one), with the impairments of their link configs.

    Args:
        master_cfg: the master config (the command direction's impairment).
        slave_cfg: the slave config (mode set to ``tmkt``; the feedback direction's impairment).
        therapist: the participant's trial.
        duration_s: simulated length [s].
        record: called with each tick's row, in :data:`TMKT_COLUMNS` order.
        realtime: tick against the wall clock.

    Returns:
        The master and slave sides after the run (their signal tables, statistics).
    """
    reference = therapist.reference
    therapist.reset()
    m_time = MASTER_COLUMNS.index("time_s")
    m_hand = MASTER_COLUMNS.index("hand_force_n")
    m_kept = [MASTER_COLUMNS.index(c) for c in _MASTER_KEPT]

    def on_tick(tick: int, master: MasterSide, slave: SlaveSide) -> None:
        srow = slave.table.data[slave.table.rows - 1].tolist()
        mrow = master.table.data[master.table.rows - 1].tolist()
        t_op = mrow[m_time]
        record(
            (
                *srow,
                mrow[m_hand],
                reference.position_m(t_op),
                reference.velocity_m_s(t_op),
                slave.station.sim.patient_force_n,
                *(mrow[i] for i in m_kept),
            )
        )

    result = run_pair(
        master_cfg,
        tmkt_config(slave_cfg),
        therapist,
        duration_s,
        "realtime" if realtime else "lockstep",
        on_tick=on_tick,
    )
    return result.master, result.slave


def link_profile(master_cfg: MasterConfig, slave_cfg: SlaveConfig) -> dict[str, Any]:
    """Both directions' impairments, as recorded in an episode's metadata."""
    return {
        "command": dataclasses.asdict(master_cfg.link.impairment),
        "feedback": dataclasses.asdict(slave_cfg.link.impairment),
    }


def session_config(master_cfg: MasterConfig, slave_cfg: SlaveConfig) -> dict[str, Any]:
    """The full configuration of a session as a JSON object (for the episodes' metadata)."""
    out: dict[str, Any] = config_json(
        {"master": dataclasses.asdict(master_cfg), "slave": dataclasses.asdict(slave_cfg)}
    )
    return out


def run_tmkt_trial_processes(
    master_config: str | None,
    slave_config: str | None,
    participant: int,
    trial: int,
    duration_s: float,
    seed: int,
    work_dir: Path,
    reference: ReferenceTrajectory,
    patient: PatientConfig,
    record: Callable[[tuple[float, ...]], None],
    *,
    start_timeout_s: float = 60.0,
) -> int:
    """One real-time TMKT trial over two processes (``telerehab slave`` and ``telerehab master``).

    The slave starts first and serves the master when it comes; the master runs the trial for
    ``duration_s`` and exits; the slave is then stopped (SIGTERM, a clean stop). The episode is
    the slave's rows from the first command it accepted, with the master's columns resampled
    onto the slave's wall-clock timestamps (linear interpolation; ``master_wall_time_s`` says
    when the master's row was); the patient force is computed from the drawer opening and the
    patient config.

    Args:
        master_config: the master's TOML (None: built-in defaults, connecting to
            tcp/127.0.0.1:7447).
        slave_config: the slave's TOML (None: built-in defaults, listening there).
        participant: participant number.
        trial: trial number.
        duration_s: the master's run [s].
        seed: the session seed (both sides).
        work_dir: where the two processes write their signals and logs.
        reference: the participant's reference (for the ``reference_*`` columns).
        patient: the slave's patient config (for ``patient_force_n``).
        record: called with each row, in :data:`TMKT_COLUMNS` order.
        start_timeout_s: how long to wait for each process [s] beyond the trial.

    Returns:
        Rows recorded.

    Raises:
        TransportError: a process failed (its last output is in the message).
    """
    common = ["--clock", "realtime", "--seed", str(seed)]
    with Pair(work_dir) as pair:
        slave = pair.start(
            "slave", common, config=Path(slave_config) if slave_config else None
        )
        master = pair.start(
            "master",
            [*common, "--duration-s", str(duration_s), "--participant", str(participant),
             "--trial", str(trial)],
            config=Path(master_config) if master_config else None,
        )
        try:
            master_code = master.wait(duration_s + start_timeout_s)
        except SideTimeoutError as exc:
            raise TransportError(
                f"master process did not finish in {duration_s + start_timeout_s:.0f} s"
            ) from exc
        try:
            slave_code: int | None = slave.stop(start_timeout_s)  # a clean stop
        except SideTimeoutError:
            slave_code = slave.returncode
        if master_code != 0 or slave_code not in _CLEAN_STOP:
            text = master.log_text() or slave.log_text()
            tail = text.strip().splitlines()[-3:]
            raise TransportError(
                f"TMKT trial over two processes failed (master exit {master_code}, slave "
                f"exit {slave_code}): {' | '.join(tail)}"
            )
        s = np.load(slave.out_file(".npz"))
        m = np.load(master.out_file(".npz"))
    accepted = s["accepted"]
    first = int(np.argmax(accepted > 0)) if np.any(accepted > 0) else accepted.size
    m_wall = m["wall_time_s"]
    # The slave's rows while the master ran: from its first accepted command to the master's
    # last row (after that the slave holds, waiting for a master).
    last = max(first, int(np.searchsorted(s["wall_time_s"], m_wall[-1], side="right")))
    s_wall = s["wall_time_s"][first:last]
    m_cols = {c: np.interp(s_wall, m_wall, m[c]) for c in MASTER_COLUMNS if c != "tick"}
    t_op = m_cols["time_s"]
    drawer = s["drawer_m"][first:last]
    if patient.enabled:
        f_patient = patient.stiffness_n_m * (patient.rest_position_m - drawer)
        f_patient = f_patient + patient.active_effort_n
    else:
        f_patient = np.zeros_like(drawer)
    ref_x = np.array([reference.position_m(t) for t in t_op])
    ref_v = np.array([reference.velocity_m_s(t) for t in t_op])
    slave_rows = np.column_stack([s[c][first:last] for c in SLAVE_COLUMNS])
    rows = np.column_stack(
        [
            slave_rows,
            m_cols["hand_force_n"],
            ref_x,
            ref_v,
            f_patient,
            *(m_cols[c] for c in _MASTER_KEPT),
        ]
    )
    for row in rows.tolist():
        record(tuple(row))
    return int(rows.shape[0])


def record_trial(
    dataset: Dataset,
    master_cfg: MasterConfig,
    slave_cfg: SlaveConfig,
    participant: int,
    modality: Modality,
    trial: int,
    duration_s: float,
    *,
    realtime: bool = False,
    processes: bool = False,
    master_config: str | None = None,
    slave_config: str | None = None,
    episode_id: str | None = None,
) -> EpisodeInfo:
    """Run one demonstration trial and record it as an episode of ``dataset``.

    Rows are streamed to the recorder as the trial runs (a kill loses at most its last
    chunks, see :class:`telerehab.data.recorder.EpisodeRecorder`); a trial that raises is
    marked incomplete.

    Args:
        dataset: where to record.
        master_cfg: the therapist population, the seed, the master and command link.
        slave_cfg: the patient's side and the feedback link.
        participant: participant number.
        modality: ``"rmkt"`` or ``"tmkt"``.
        trial: trial number.
        duration_s: simulated length [s].
        realtime: tick against the wall clock.
        processes: TMKT over two real-time processes (:func:`run_tmkt_trial_processes`,
            with ``master_config`` and ``slave_config``); RMKT has no link and runs here.
        master_config: the master's TOML path for ``processes``.
        slave_config: the slave's TOML path for ``processes``.
        episode_id: the episode's id (see :meth:`Dataset.begin_episode`); None: the next.

    Returns:
        The finished episode's metadata.
    """
    therapist = build_therapist(master_cfg, participant=participant, trial=trial)
    meta = EpisodeMeta(
        participant=participant,
        modality=modality,
        trial=trial,
        control_period_s=slave_cfg.sim.timestep_s,
        seed=master_cfg.seed,
        link_profile=link_profile(master_cfg, slave_cfg)
        if modality == "tmkt"
        else {"link": "none"},
        config=session_config(master_cfg, slave_cfg),
    )
    rec: EpisodeRecorder
    with dataset.begin_episode(meta, COLUMNS[modality], episode_id=episode_id) as rec:
        if modality == "rmkt":
            run_rmkt_trial(
                slave_cfg, therapist, duration_s, rec.append_row, realtime=realtime,
                reference=therapist.reference,
            )
        elif processes:
            with tempfile.TemporaryDirectory(prefix="telerehab-trial-") as work:
                run_tmkt_trial_processes(
                    master_config,
                    slave_config,
                    participant,
                    trial,
                    duration_s,
                    master_cfg.seed,
                    Path(work),
                    therapist.reference,
                    slave_cfg.patient,
                    rec.append_row,
                )
        else:
            run_tmkt_trial(
                master_cfg, slave_cfg, therapist, duration_s, rec.append_row, realtime=realtime
            )
    return dataset.info(rec.episode_id)


def record_session(
    dataset: Dataset,
    master_cfg: MasterConfig,
    slave_cfg: SlaveConfig,
    plan: SessionPlan,
    *,
    realtime: bool = False,
    progress: Callable[[str], None] | None = None,
    skip: Iterable[tuple[int, Modality, int]] = (),
    processes: bool = False,
    master_config: str | None = None,
    slave_config: str | None = None,
    jobs: int = 1,
) -> list[EpisodeInfo]:
    """Record every trial of ``plan`` into ``dataset``, one episode each.

    Args:
        dataset: where to record.
        master_cfg: master config (seed, therapist population).
        slave_cfg: slave config.
        plan: participants, trials, modalities, duration.
        realtime: tick against the wall clock.
        progress: called after each trial with a short description.
        skip: (participant, modality, trial) already recorded (a resumed session).
        processes: TMKT trials over two real-time processes (see :func:`record_trial`).
        master_config: the master's TOML path for ``processes``.
        slave_config: the slave's TOML path for ``processes``.
        jobs: trials recorded at once, each in a worker process (lockstep only). Episode ids
            follow the plan's order whatever finishes first, and every trial is seeded by its
            participant and number, so the dataset's content is the same for any value.

    Returns:
        The recorded episodes, in the plan's order.

    Raises:
        ConfigError: ``jobs`` is not a whole number ≥ 1, or > 1 on the wall clock.
    """
    check_jobs(jobs)
    if jobs > 1 and (realtime or processes):
        raise ConfigError(
            f"jobs = {jobs}: real-time trials are recorded one at a time (sharing the CPU they "
            "would miss their deadlines); use jobs = 1"
        )
    done = set(skip)
    keys = [key for key in plan.trial_keys() if key not in done]
    # In parallel the ids are planned here, in the plan's order; in turn each takes the next.
    first = int(dataset.next_episode_id()) if jobs > 1 else 0
    units = [
        _TrialUnit(
            dataset.root, master_cfg, slave_cfg, participant, modality, trial,
            plan.trial_duration_s, f"{first + i:06d}" if jobs > 1 else None,
        )
        for i, (participant, modality, trial) in enumerate(keys)
    ]

    def finished(index: int, info: EpisodeInfo) -> None:
        unit = units[index]
        _LOG.info(
            "episode %s: participant %d %s trial %d (%d rows)",
            info.episode_id, unit.participant, unit.modality, unit.trial, info.rows,
        )
        if progress is not None:
            progress(f"P{unit.participant} {unit.modality.upper()} trial {unit.trial + 1}")

    if jobs == 1:  # here, on the dataset object given (and with its real-time options)
        infos = []
        for index, unit in enumerate(units):
            info = record_trial(
                dataset, master_cfg, slave_cfg, unit.participant, unit.modality, unit.trial,
                plan.trial_duration_s, realtime=realtime, processes=processes,
                master_config=master_config, slave_config=slave_config,
            )
            finished(index, info)
            infos.append(info)
        return infos
    return run_units(_record_unit, units, jobs, finished)


@dataclass(frozen=True, slots=True)
class _TrialUnit:
    """One lockstep trial for a worker process: the dataset folder and what to record."""

    dataset_root: Path
    master_cfg: MasterConfig
    slave_cfg: SlaveConfig
    participant: int
    modality: Modality
    trial: int
    duration_s: float
    episode_id: str | None


def _record_unit(unit: _TrialUnit) -> EpisodeInfo:
    """Record one trial into the dataset at ``unit.dataset_root`` (a worker's side)."""
    # No recovery: the other workers' episodes are being recorded right now.
    dataset = Dataset.open(unit.dataset_root, recover=False)
    return record_trial(
        dataset, unit.master_cfg, unit.slave_cfg, unit.participant, unit.modality, unit.trial,
        unit.duration_s, episode_id=unit.episode_id,
    )


def recorded_keys(infos: Sequence[EpisodeInfo]) -> set[tuple[int, Modality, int]]:
    """(participant, modality, trial) of the usable (complete or recovered) episodes."""
    return {
        (i.meta.participant, i.meta.modality, i.meta.trial)
        for i in infos
        if i.status in ("complete", "recovered")
    }
