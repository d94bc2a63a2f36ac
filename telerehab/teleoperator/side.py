"""The therapist side of a TMKT session per tick: feedback in, hand and device, command out."""

from __future__ import annotations

import logging
import math
import secrets
import time
from typing import Final

import numpy as np

from telerehab.config.master import MasterConfig
from telerehab.data.signals import SignalTable
from telerehab.link.codec import encode
from telerehab.link.inbox import Inbox
from telerehab.link.messages import (
    POSITION_LIMIT_M,
    SCHEMA_VERSION,
    VELOCITY_LIMIT_M_S,
    CommandFlags,
    CommandMsg,
    FeedbackMsg,
)
from telerehab.link.receiver import LinkReceiver, LinkStats
from telerehab.passivity import MasterPassivity
from telerehab.teleoperator.hd2 import HapticDevice
from telerehab.teleoperator.operators.base import Operator, OperatorView
from telerehab.teleoperator.operators.therapist import SimulatedTherapist
from telerehab.teleoperator.reflection import ForceReflection

_LOG = logging.getLogger(__name__)

MASTER_COLUMNS: Final = (
    "tick",
    "time_s",
    "wall_time_s",
    "handle_m",
    "handle_m_s",
    "cmd_position_m",
    "cmd_velocity_m_s",
    "hand_force_n",
    "rendered_force_n",
    "feedback_force_n",
    "seen_drawer_m",
    "slave_position_m",
    "feedback_age_s",
    "link_up",
    "accepted",
    "energy_in_j",
    "energy_out_j",
    "pc_dissipated_j",
    "pc_damping_n_s_m",
)
"""Columns of the master's signal table, per tick (positions of the handle in device
coordinates; command and seen positions in task coordinates)."""

_ENABLE: Final = int(CommandFlags.ENABLE)
_RESUME_MIN_M: Final = 0.002
"""A drawer opened further than this when the master joins means the session is resumed."""


def _clip(value: float, limit: float) -> float:
    return limit if value > limit else -limit if value < -limit else value


class MasterSide:
    """The master's per-tick logic, independent of clock and transport.

    Each tick: the feedback due is checked by the receiver; the force to render is the latest
    measured F_e scaled (direct force reflection), or nothing when the feedback is older than
    ``feedback_timeout_s`` (a stale force is not rendered); the operator sees the latest drawer
    position the feedback carried and pushes the handle; the device moves; the command carries
    the handle's motion scaled into the slave's workspace.

    The operator starts when the first feedback arrives (a person starts when they see the
    task). If the drawer is already open then — this master joins a session another master
    began — the handle is mapped onto the slave's position and a simulated therapist picks up
    their reference where it passes the drawer's opening, so the session resumes, not restarts.

    Args:
        cfg: the master configuration.
        operator: who holds the handle (simulated therapist, replay, ...).
        realtime: whether wall-clock delay statistics are meaningful.
        capacity_ticks: rows to allocate for the signal table.
    """

    def __init__(
        self, cfg: MasterConfig, operator: Operator, *, realtime: bool, capacity_ticks: int
    ) -> None:
        self.cfg = cfg
        self.dt_s = cfg.timestep_s
        self.operator = operator
        self.device = HapticDevice(cfg.device, self.dt_s)
        self.reflection = ForceReflection(cfg.reflection, self.device.position_m)
        link = cfg.link
        self.session_id = link.session_id
        receiver = link.receiver(self.dt_s, cfg.feedback_timeout_s)
        self.inbox = Inbox(LinkReceiver.for_feedback(receiver), realtime)
        self.epoch = secrets.randbits(62)
        self.table = SignalTable(MASTER_COLUMNS, capacity_ticks)
        self.feedback_timeout_s = cfg.feedback_timeout_s
        self._link_up = False
        self._seq = 0
        self._first_tick: int | None = None
        self._time_offset_s = 0.0
        self._force_f = 0.0
        cut_hz = cfg.reflection.force_filter_hz
        self._force_alpha = 1.0 - math.exp(-2.0 * math.pi * cut_hz * self.dt_s)
        self.resumed_at_m: float | None = None
        """The drawer opening at which this master took over a running session, if it did."""
        self.passivity = MasterPassivity(cfg.passivity, self.dt_s)
        """The passivity controller (variable damper) on the rendered force."""
        self._pc_on = cfg.passivity.enabled
        # The master-port damper: with TDPA, and alone in the ``off_damped`` ablation.
        self._injection_b = (
            cfg.passivity.injection_damping_n_s_m if cfg.passivity.damped else 0.0
        )
        self._flags = _ENABLE | (int(CommandFlags.PASSIVITY) if self._pc_on else 0)

    def stats(self) -> LinkStats:
        """The feedback receiver's statistics."""
        return self.inbox.stats()

    def step(self, tick: int, now_s: float, received: list[bytes]) -> bytes:
        """Run one tick.

        Args:
            tick: the loop tick.
            now_s: the clock's now (monotonic deadline [s] or tick × period).
            received: the feedback payloads due at this tick.

        Returns:
            The encoded command of this tick.
        """
        wall_ns = time.time_ns()
        inbox = self.inbox
        fb = inbox.take(received, tick, now_s, wall_ns)
        if self._first_tick is None and fb is not None:
            self._start(tick, fb)
        age_s = now_s - inbox.latest_time_s  # inbox.age_s(now_s), without the call
        up = fb is not None and age_s < self.feedback_timeout_s
        if up != self._link_up:
            self._link_up = up
            _LOG.log(
                logging.INFO if up else logging.WARNING,
                "master: feedback %s at tick %d",
                "up" if up else f"lost ({age_s * 1e3:.0f} ms old)",
                tick,
            )
        force_e = fb.force_n if up and fb is not None else 0.0
        self._force_f += self._force_alpha * (force_e - self._force_f)
        rendered = self.reflection.render_n(self._force_f)
        device = self.device
        # The port is observed in both modes; the PC acts only with TDPA on. F_m opposes
        # positive motion of the handle: minus the force rendered on it. With TDPA on (and in
        # ``off_damped``), the network's own damper (``injection_damping_n_s_m``) is part of F_sd.
        if fb is not None:
            self.passivity.port.receive(fb.energy_in_j, fb.energy_out_j)
        v_m = device.velocity_m_s
        rendered = -self.passivity.force(-rendered + self._injection_b * v_m, v_m)
        reflection = self.reflection
        if self._first_tick is None:
            time_s = 0.0
            hand = 0.0
        else:
            time_s = (tick - self._first_tick) * self.dt_s + self._time_offset_s
            # Positional (time, handle position, handle velocity, seen drawer): keywords
            # cost a third of the construction.
            view = OperatorView(
                time_s,
                reflection.to_slave_position_m(device.position_m),
                reflection.to_slave_velocity_m_s(device.velocity_m_s),
                fb.drawer_position_m if fb is not None else None,
            )
            hand = self.operator.hand_force_n(view)
        state = device.step(hand, rendered)
        x_cmd = _clip(reflection.to_slave_position_m(state.position_m), POSITION_LIMIT_M)
        v_cmd = _clip(reflection.to_slave_velocity_m_s(state.velocity_m_s), VELOCITY_LIMIT_M_S)
        passivity = self.passivity
        port = passivity.port
        self.table.append(
            (
                float(tick),
                time_s,
                wall_ns * 1e-9,
                state.position_m,
                state.velocity_m_s,
                x_cmd,
                v_cmd,
                hand,
                state.rendered_force_n,
                force_e,
                fb.drawer_position_m if fb is not None else float("nan"),
                fb.position_m if fb is not None else float("nan"),
                age_s if fb is not None else float("nan"),
                1.0 if up else 0.0,
                float(inbox.accepted),
                port.e_in_j,
                port.e_out_j,
                passivity.dissipated_j,
                passivity.damping_n_s_m,
            )
        )
        # Positional, in field order (keywords cost as much as the tuple itself).
        command = CommandMsg(
            SCHEMA_VERSION,
            self.session_id,
            self._seq,
            tick,  # sender_tick
            time_s,  # sender_time_s
            wall_ns,  # sender_wall_time_ns
            x_cmd,  # position_m
            v_cmd,  # velocity_m_s
            port.e_in_j,
            port.e_out_j,
            self._flags,
            self.epoch,
        )
        self._seq += 1
        return encode(command)

    def _start(self, tick: int, fb: FeedbackMsg) -> None:
        """Start the operator at the first feedback; resume if the drawer is already open."""
        self._first_tick = tick
        if fb.drawer_position_m <= _RESUME_MIN_M:
            return
        self.resumed_at_m = fb.drawer_position_m
        self.reflection.reset(
            self.device.position_m - fb.position_m / self.cfg.reflection.position_scale
        )
        if isinstance(self.operator, SimulatedTherapist):
            reference = self.operator.reference
            grid_s = np.arange(0.0, reference.end_s + self.dt_s, self.dt_s)
            positions_m, _ = reference.sample(grid_s)
            index = int(np.searchsorted(positions_m, fb.drawer_position_m))
            self._time_offset_s = float(grid_s[min(index, grid_s.size - 1)])
        _LOG.info(
            "master: resuming a session with the drawer at %.1f mm (reference time %.2f s)",
            fb.drawer_position_m * 1e3,
            self._time_offset_s,
        )
