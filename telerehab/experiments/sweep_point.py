"""One point of the delay sweep: demonstrations, the stiff contact, learning and imitation."""

from __future__ import annotations

import dataclasses
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np

from telerehab.config.dump import to_toml
from telerehab.config.master import MasterConfig
from telerehab.config.slave import SlaveConfig
from telerehab.data import Dataset, EpisodeInfo
from telerehab.experiments.demonstrations import (
    TMKT_COLUMNS,
    SessionPlan,
    record_session,
    run_tmkt_trial_processes,
    tmkt_config,
)
from telerehab.experiments.imitation import run_imitation
from telerehab.experiments.modality import demonstrations_of
from telerehab.experiments.sweep_config import SweepConfig, link_configs
from telerehab.experiments.sweep_metrics import (
    Columns,
    contact_metrics,
    demo_metrics,
    point_verdict,
)
from telerehab.learning.errors import TrainingDataError
from telerehab.learning.skill import LearnConfig, learn_skill, save_skill
from telerehab.link.zenoh_transport import free_loopback_port
from telerehab.passivity import PassivityMode
from telerehab.robot.columns import SLAVE_COLUMNS
from telerehab.session import run_pair
from telerehab.teleoperator.build import build_operator, build_therapist

BLOCKED_AT_M: Final = 0.20
"""The stiff-contact condition: an obstacle stops the drawer here while the therapist pushes on."""


@dataclass(frozen=True, slots=True)
class SweepPoint:
    """One point of the sweep: everything its worker needs (picklable)."""

    out: Path
    cfg: SweepConfig
    master: MasterConfig
    slave: SlaveConfig
    delay_ms: float
    mode: PassivityMode

    @property
    def name(self) -> str:
        """The point's folder and file name, e.g. ``d50ms_tdpa``."""
        return f"d{self.delay_ms:g}ms_{self.mode}"


def run_sweep_point(point: SweepPoint) -> tuple[dict[str, Any], Columns]:
    """Demonstrations, the stiff contact, learning and imitation at one delay and setting.

    Depends on the point alone (its seeds come from the configs), so that the sweep gives the
    same rows whether the points run in turn or in worker processes.

    Returns:
        (the report row, the stiff-contact trial's columns).
    """
    out, cfg, delay, mode, name = point.out, point.cfg, point.delay_ms, point.mode, point.name
    mcfg, scfg = link_configs(point.master, point.slave, delay, cfg, mode)
    limit = point.slave.safety.max_force_n
    dataset = Dataset.create(out / "datasets" / name)
    plan = SessionPlan(
        participants=(cfg.participant,),
        trials=cfg.trials,
        modalities=("tmkt",),
        trial_duration_s=cfg.trial_duration_s + 2e-3 * delay,
    )
    realtime = cfg.clock == "realtime"
    if realtime:
        files = _process_configs(out / "configs" / name, name, mcfg, tmkt_config(scfg))
        infos = record_session(
            dataset, mcfg, scfg, plan, processes=True,
            master_config=str(files[0]), slave_config=str(files[1]),
        )
    else:
        infos = record_session(dataset, mcfg, scfg, plan)
    row: dict[str, Any] = {
        "delay_ms": delay,
        "passivity": mode,
        "jitter_ms": delay * cfg.jitter_pct / 100.0,
        "loss_pct": cfg.loss_pct,
    }
    row.update(demo_metrics(dataset, infos, mcfg.reflection.force_scale))
    run = (
        _contact_trial_processes(out / "configs" / name, name, mcfg, scfg, cfg)
        if realtime
        else _contact_trial(mcfg, scfg, cfg)
    )
    dt = scfg.sim.timestep_s
    contact = contact_metrics(run, dt)
    np.savez(out / "contact" / f"{name}.npz", **run)  # type: ignore[arg-type]
    row.update({f"contact_{k}": v for k, v in contact.items()})
    gain = mcfg.reflection.force_scale / mcfg.reflection.position_scale
    row.update(point_verdict(dataset, infos, run, dt, gain, limit))
    row["energy_dissipated_j"] = row["demo_dissipated_j"] + contact["dissipated_j"]
    row.update(_learn_and_imitate(out, name, dataset, infos, LearnConfig(seed=cfg.seed), scfg, cfg))
    return row, run


def _contact_configs(
    mcfg: MasterConfig, scfg: SlaveConfig, cfg: SweepConfig
) -> tuple[MasterConfig, SlaveConfig]:
    """The stiff-contact condition: the drawer blocked, the therapist pushing on at the end."""
    blocked = dataclasses.replace(
        tmkt_config(scfg), drawer=dataclasses.replace(scfg.drawer, blocked_at_m=BLOCKED_AT_M)
    )
    return dataclasses.replace(mcfg, push_after_reference_n=cfg.push_n), blocked


def _contact_duration_s(mcfg: MasterConfig, cfg: SweepConfig) -> float:
    therapist = build_therapist(mcfg, participant=cfg.participant, trial=0)
    return therapist.reference.end_s + 5.0 + 2e-3 * max(cfg.delays_ms)


def _contact_trial(mcfg: MasterConfig, scfg: SlaveConfig, cfg: SweepConfig) -> Columns:
    pushing, blocked = _contact_configs(mcfg, scfg, cfg)
    operator = build_operator(pushing, participant=cfg.participant, trial=0)
    result = run_pair(pushing, blocked, operator, _contact_duration_s(mcfg, cfg), "lockstep")
    st, mt = result.slave.table, result.master.table
    run = {f"slave_{c}": st.column(c) for c in st.columns}
    run.update({f"master_{c}": mt.column(c) for c in mt.columns})
    return run


def _process_configs(
    folder: Path, name: str, mcfg: MasterConfig, scfg: SlaveConfig
) -> tuple[Path, Path]:
    """The two processes' TOML files of one sweep point: its configs, on a free loopback port."""
    folder.mkdir(parents=True, exist_ok=True)
    endpoint = f"tcp/127.0.0.1:{free_loopback_port()}"
    session = "sweep-" + name.replace(".", "p")
    files = []
    for role, side in (("master", mcfg), ("slave", scfg)):
        network = dataclasses.replace(
            side.link.network,
            listen=(endpoint,) if role == "slave" else (),
            connect=(endpoint,) if role == "master" else (),
        )
        link = dataclasses.replace(side.link, session_id=session, network=network)
        path = folder / f"{role}.toml"
        path.write_text(to_toml(dataclasses.replace(side, link=link)))
        files.append(path)
    return files[0], files[1]


def _contact_trial_processes(
    folder: Path, name: str, mcfg: MasterConfig, scfg: SlaveConfig, cfg: SweepConfig
) -> Columns:
    """The stiff contact as two real-time processes over Zenoh; master columns on slave time."""
    pushing, blocked = _contact_configs(mcfg, scfg, cfg)
    master_toml, slave_toml = _process_configs(folder / "contact", name, pushing, blocked)
    therapist = build_therapist(mcfg, participant=cfg.participant, trial=0)
    rows: list[tuple[float, ...]] = []
    with tempfile.TemporaryDirectory(prefix="telerehab-contact-") as work:
        run_tmkt_trial_processes(
            str(master_toml), str(slave_toml), cfg.participant, 0,
            _contact_duration_s(mcfg, cfg), cfg.seed, Path(work), therapist.reference,
            blocked.patient, rows.append,
        )
    table = np.array(rows, dtype=float).reshape(-1, len(TMKT_COLUMNS))
    n_slave = len(SLAVE_COLUMNS)
    run = {f"slave_{c}": table[:, i] for i, c in enumerate(SLAVE_COLUMNS)}
    run.update({c: table[:, i] for i, c in enumerate(TMKT_COLUMNS) if i >= n_slave})
    run["master_hand_force_n"] = run.pop("hand_force_n")
    return run


def _learn_and_imitate(
    out: Path,
    name: str,
    dataset: Dataset,
    infos: Sequence[EpisodeInfo],
    learn_cfg: LearnConfig,
    scfg: SlaveConfig,
    cfg: SweepConfig,
) -> dict[str, Any]:
    try:
        demos = demonstrations_of(dataset, infos, learn_cfg)
        skill = learn_skill(demos, learn_cfg, metadata={"sweep_point": name})
    except TrainingDataError as exc:
        return {"gmr_var_mean": None, "imitation_reached": False, "imitation_error": str(exc)}
    save_skill(out / "models" / f"{name}.npz", skill)
    result = run_imitation(scfg, skill, cfg.imitation_duration_s)
    return {
        "gmr_var_mean": result.var_mean_m2_s2 * 1e6,
        "imitation_reached": result.reached,
        "imitation_final_position_m": result.final_position_m,
        "imitation_goal_m": result.goal_m,
    }

