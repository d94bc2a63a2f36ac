"""One side of a session drawn in Rerun: its signal rows, 3-D frames, link statistics, events."""

from __future__ import annotations

import math
import time
from typing import Final

import numpy as np
import rerun as rr
from numpy.typing import NDArray

from telerehab.viz import entities
from telerehab.viz.mujoco_scene import MujocoScene
from telerehab.viz.protocol import SourceInfo
from telerehab.viz.rerun_sink import RerunSink, time_columns
from telerehab.viz.sink import TextLevel

F64 = NDArray[np.float64]

TIMELINE_COLUMNS: Final = ("tick", "time_s", "wall_time_s")
"""Table columns that become timelines rather than series."""
FORCE_ARROW_M_PER_N: Final = 0.005
"""Length of the force arrows in the 3-D views [m/N] (20 N: 10 cm)."""
DISPLAY_HZ: Final = 30.0
"""Rate of 3-D frames drawn from table rows (the master device), in simulated time [Hz]."""
FLUSH_S: Final = 0.25
"""The worker logs queued rows and frames at most this often [s] (wall clock)."""
_RECENT_S: Final = 2.0
_SPRING_COILS: Final = 12
_SPRING_OFFSET_M: Final = np.array([0.0, 0.0, -0.09])
"""Where the patient spring is drawn, relative to the drawer front's centre [m] (below the
handle, so that the arm does not hide it)."""
_LEVELS: Final[dict[str, TextLevel]] = {"DEBUG": "DEBUG", "INFO": "INFO", "WARN": "WARN",
                                        "ERROR": "ERROR"}


def _zigzags(starts_m: F64, end_m: F64, side_m: F64, coils: int) -> F64:
    """Flat zigzag springs from each start to one end, swinging along ``side_m``.

    Args:
        starts_m: the moving ends, shape (n, 3) [m].
        end_m: the fixed end, shape (3,) [m].
        side_m: the zigzag's half-width and direction, shape (3,) [m].
        coils: number of coils.

    Returns:
        Points, shape (n, 2·coils + 2, 3): p = start + t (end − start) ± side.
    """
    t = np.linspace(0.0, 1.0, 2 * coils + 2)
    swing = np.zeros(t.size)
    swing[1:-1] = np.where(np.arange(1, t.size - 1) % 2 == 1, 1.0, -1.0)
    span = end_m - starts_m
    pts: F64 = (
        starts_m[:, None, :] + t[None, :, None] * span[:, None, :] + swing[None, :, None] * side_m
    )
    return pts


class SessionLogger:
    """Draws what one side sends (see :mod:`telerehab.viz.protocol`).

    - rows → ``<role>/signals/<column>`` (one series per column, timelines ``sim_time``,
      ``tick``, ``wall_time``), in real time ``<role>/loop/lateness_ms`` (each tick's wall-clock
      stamp against its deadline), on the slave ``slave/signals/patient_force_n`` (the spring's
      pull at the drawer opening); on the master the device in 3-D at :data:`DISPLAY_HZ`;
    - poses (slave) → the robot and drawer bodies, the wrist force arrow along the task axis
      and the patient spring, in ``slave/world``;
    - link statistics → ``<role>/link/<field>``; events → ``<role>/events``.

    Args:
        sink: the Rerun sink.
        info: the side's description.
        signal_hz: rate of the ``signals`` and ``loop`` series [Hz]; 0 logs every tick. Below
            the loop rate, every k-th tick's row is logged and the lateness series keeps the
            worst tick of each k.
        flush_s: least wall time between two :meth:`flush` calls that log [s].
    """

    def __init__(
        self,
        sink: RerunSink,
        info: SourceInfo,
        *,
        signal_hz: float = 0.0,
        flush_s: float = FLUSH_S,
    ) -> None:
        self.sink = sink
        self.flush_s = flush_s
        self.info = info
        self._every = max(1, round(1.0 / (signal_hz * info.period_s))) if signal_hz > 0 else 1
        self.rec = sink.recording
        role = info.role
        self._signals = entities.signals(role)
        self._index = {name: i for i, name in enumerate(info.columns)}
        self._series = [c for c in info.columns if c not in TIMELINE_COLUMNS]
        self._recent: F64 = np.empty((0, len(info.columns)))
        self._pending_rows: list[F64] = []
        self._carry: F64 = np.empty((0, len(info.columns)))
        self._pending_poses: list[F64] = []
        self._flushed_s = time.monotonic()
        self._lateness_base_s = math.inf
        self._frame_ticks = max(1, round(1.0 / (DISPLAY_HZ * info.period_s)))
        self.scene: MujocoScene | None = None
        if role == "slave" and info.scene is not None:
            self._init_slave_scene(info.scene)
        if role == "master" and info.device_workspace_m is not None:
            self._init_device(info.device_workspace_m)

    # ----------------------------------------------------------------------------- setup
    def _init_slave_scene(self, scene_name: str) -> None:
        from telerehab.robot.rehab_sim import load_model

        model = load_model(scene_name)
        self.rec.log(entities.WORLD, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        scene = MujocoScene(model, entities.WORLD)
        home = model.key("home").qpos.copy() if model.nkey else model.qpos0.copy()
        scene.log_static(self.rec, home)
        self.scene = scene
        self._grip_site = model.site("grip").id
        self._drawer_body: int | None = None
        self._axis = np.array([-1.0, 0.0, 0.0])
        self._front_closed_m = np.zeros(3)
        slide = "drawer/drawer_slide"
        if any(model.joint(j).name == slide for j in range(model.njnt)):
            joint = model.joint(slide)
            self._drawer_qpos = int(joint.qposadr[0])
            self._drawer_body = model.body("drawer/drawer").id
            closed = home.copy()
            closed[self._drawer_qpos] = 0.0
            scene.poses(closed[None, :])
            self._axis = scene.data.xaxis[joint.id].copy()
            self._front_closed_m = scene.data.xpos[self._drawer_body].copy()
        side = np.cross(self._axis, [0.0, 1.0, 0.0])
        if np.linalg.norm(side) < 1e-9:
            side = np.array([0.0, 0.0, 1.0])
        self._spring_side_m = 0.015 * side / np.linalg.norm(side)
        self.rec.log(
            entities.WRIST_FORCE,
            rr.Arrows3D.from_fields(colors=[(230, 60, 40)], radii=0.006),
            static=True,
        )
        self.rec.log(
            entities.PATIENT_SPRING,
            rr.LineStrips3D.from_fields(colors=[(60, 180, 90)], radii=0.003),
            static=True,
        )

    def _init_device(self, workspace_m: tuple[float, float]) -> None:
        lo, hi = workspace_m
        rec = self.rec
        device = entities.DEVICE
        rec.log(device, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        rec.log(
            f"{device}/rail",
            rr.LineStrips3D([[[lo, 0.0, 0.0], [hi, 0.0, 0.0]]], colors=[(150, 150, 150)],
                            radii=0.003),
            static=True,
        )
        rec.log(
            f"{device}/stops",
            rr.Boxes3D(centers=[[lo - 0.005, 0.0, 0.0], [hi + 0.005, 0.0, 0.0]],
                       half_sizes=[[0.005, 0.02, 0.02]] * 2, colors=[(90, 90, 90)] * 2,
                       fill_mode=rr.components.FillMode.Solid),
            static=True,
        )
        rec.log(
            f"{device}/handle/body",
            rr.Boxes3D(half_sizes=[[0.012, 0.02, 0.035]], colors=[(40, 90, 170)],
                       fill_mode=rr.components.FillMode.Solid),
            static=True,
        )
        rec.log(f"{device}/hand_force", rr.Arrows3D.from_fields(colors=[(44, 160, 44)],
                                                                 radii=0.004), static=True)
        rec.log(f"{device}/rendered_force", rr.Arrows3D.from_fields(colors=[(214, 39, 40)],
                                                                     radii=0.004), static=True)

    # ----------------------------------------------------------------------------- data
    def _col(self, block: F64, name: str) -> F64:
        out: F64 = block[:, self._index[name]]
        return out

    def add_rows(self, block: F64) -> None:
        """Queue a block of signal-table rows, shape (n, n_columns); see :meth:`flush`."""
        if block.shape[0]:
            self._pending_rows.append(block)

    def add_poses(self, block: F64) -> None:
        """Queue 3-D frames ``[tick, time_s, wall_time_s, qpos...]``; see :meth:`flush`."""
        if block.shape[0]:
            self._pending_poses.append(block)

    def flush(self, *, force: bool = False) -> None:
        """Log what is queued, at most every ``flush_s`` of wall time unless ``force``.

        The side sends every ~67 ms; drawing it in fewer, larger chunks (one per series per
        quarter second) costs the viewer less, live and when a file is opened.
        """
        now = time.monotonic()
        if not force and now - self._flushed_s < self.flush_s:
            return
        self._flushed_s = now
        if self._pending_rows:
            block = np.concatenate(self._pending_rows)
            self._pending_rows.clear()
            self._remember(block)
            self._carry = np.concatenate([self._carry, block])
        to_log = self._carry
        if not force and self._every > 1 and to_log.shape[0]:
            # Log whole windows of k ticks only; the last, maybe unfinished one waits.
            window = np.floor_divide(self._col(to_log, "tick"), self._every)
            cut = int(np.searchsorted(window, window[-1]))
            to_log, self._carry = to_log[:cut], to_log[cut:]
        else:
            self._carry = to_log[:0]
        # Poses first: a viewer catching up on a backlog then shows the robot where it was.
        if self._pending_poses:
            poses = np.concatenate(self._pending_poses)
            self._pending_poses.clear()
            self.poses(poses)
        self.rows(to_log)

    def rows(self, block: F64) -> None:
        """Log a block of signal-table rows, shape (n, n_columns), now."""
        if block.shape[0] == 0:
            return
        all_ticks = self._col(block, "tick")
        window = np.floor_divide(all_ticks, self._every)
        # The first row of each window of k ticks (every row when k = 1).
        starts = np.flatnonzero(np.diff(window, prepend=window[0] - 1))
        rows = block[starts] if self._every > 1 else block
        time_s, tick = self._col(rows, "time_s"), self._col(rows, "tick")
        wall = self._col(rows, "wall_time_s")
        columns = {name: self._col(rows, name) for name in self._series}
        if self.info.patient is not None and "drawer_m" in columns:
            columns["patient_force_n"] = self.info.patient.force_n(columns["drawer_m"])
        self.sink.log_signals(self._signals, columns, time_s=time_s, tick=tick, wall_time_s=wall)
        if self.info.clock == "realtime":
            # Each tick's wall stamp minus its place on the schedule; the schedule's origin is
            # the earliest such offset seen (the most punctual tick so far).
            offset_s = self._col(block, "wall_time_s") - all_ticks * self.info.period_s
            self._lateness_base_s = min(self._lateness_base_s, float(offset_s.min()))
            late_ms = np.maximum(offset_s - self._lateness_base_s, 0.0) * 1e3
            self.sink.log_signals(
                entities.loop(self.info.role),
                {entities.LATENESS: np.maximum.reduceat(late_ms, starts)},
                time_s=time_s,
                tick=tick,
                wall_time_s=wall,
            )
        if self.info.role == "master" and self.info.device_workspace_m is not None:
            self._device_frames(block)

    def _remember(self, block: F64) -> None:
        """Keep the last :data:`_RECENT_S` of rows, to stamp the 3-D frames' forces."""
        recent = np.concatenate([self._recent, block])
        keep = max(1, round(_RECENT_S / self.info.period_s))
        self._recent = recent[-keep:]

    def _device_frames(self, block: F64) -> None:
        tick = self._col(block, "tick")
        pick = np.flatnonzero(np.mod(tick, self._frame_ticks) == 0)
        if pick.size == 0:
            return
        rows = block[pick]
        indexes = time_columns(
            self._col(rows, "time_s"), self._col(rows, "tick"), self._col(rows, "wall_time_s")
        )
        x = self._col(rows, "handle_m")
        zero = np.zeros_like(x)
        device = entities.DEVICE
        rec = self.rec
        rec.send_columns(
            f"{device}/handle",
            indexes=indexes,
            columns=rr.Transform3D.columns(translation=np.column_stack([x, zero, zero])),
        )
        for name, column, z in (("hand_force", "hand_force_n", 0.05),
                                ("rendered_force", "rendered_force_n", -0.05)):
            force = np.nan_to_num(self._col(rows, column))
            rec.send_columns(
                f"{device}/{name}",
                indexes=indexes,
                columns=rr.Arrows3D.columns(
                    origins=np.column_stack([x, zero, zero + z]),
                    vectors=np.column_stack([force * FORCE_ARROW_M_PER_N, zero, zero]),
                ),
            )

    def _lookup(self, ticks: F64, name: str) -> F64:
        """``name`` at the given ticks from the recent rows (the latest row before, if absent)."""
        recent = self._recent
        if recent.shape[0] == 0:
            return np.zeros(ticks.shape)
        have = self._col(recent, "tick")
        idx = np.clip(np.searchsorted(have, ticks, side="right") - 1, 0, have.size - 1)
        out: F64 = np.nan_to_num(self._col(recent, name)[idx])
        return out

    def poses(self, block: F64) -> None:
        """Log 3-D frames ``[tick, time_s, wall_time_s, qpos...]``, shape (n, 3 + nq), now."""
        scene = self.scene
        if scene is None or block.shape[0] == 0:
            return
        ticks, time_s, wall = block[:, 0], block[:, 1], block[:, 2]
        qpos = block[:, 3:]
        poses = scene.poses(qpos, sites=(self._grip_site,))
        indexes = time_columns(time_s, ticks, wall)
        rec = self.rec
        scene.send_poses(rec, indexes, poses)
        grip = poses.site_m[:, 0]
        force = self._lookup(ticks, "force_n")
        rec.send_columns(
            entities.WRIST_FORCE,
            indexes=indexes,
            columns=rr.Arrows3D.columns(
                origins=grip, vectors=force[:, None] * self._axis * FORCE_ARROW_M_PER_N
            ),
        )
        if self._drawer_body is not None and self.info.patient is not None:
            drawer = qpos[:, self._drawer_qpos]
            anchor = (
                self._front_closed_m
                + self.info.patient.rest_position_m * self._axis
                + _SPRING_OFFSET_M
            )
            fronts = self._front_closed_m + drawer[:, None] * self._axis + _SPRING_OFFSET_M
            strips = _zigzags(fronts, anchor, self._spring_side_m, _SPRING_COILS)
            rec.send_columns(
                entities.PATIENT_SPRING,
                indexes=indexes,
                columns=rr.LineStrips3D.columns(strips=list(strips)),
            )

    def link(self, values: F64) -> None:
        """Log one link-statistics sample ``[tick, time_s, wall_time_s, *LINK_FIELDS]``."""
        tick, time_s, wall = values[0:1], values[1:2], values[2:3]
        columns = {name: values[3 + i : 4 + i] for i, name in enumerate(entities.LINK_FIELDS)}
        self.sink.log_signals(
            entities.link(self.info.role), columns, time_s=time_s, tick=tick, wall_time_s=wall
        )

    def event(self, tick: int, time_s: float, wall_time_s: float, level: str, text: str) -> None:
        """Log one event line."""
        self.sink.log_text(
            entities.events(self.info.role),
            text,
            level=_LEVELS.get(level, "INFO"),
            time_s=time_s,
            tick=tick,
            wall_time_s=wall_time_s,
        )
