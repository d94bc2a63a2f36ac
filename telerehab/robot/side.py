"""The patient side of a TMKT session, one tick at a time: commands in, physics, feedback out."""

from __future__ import annotations

import logging
import math
import secrets
import time
from typing import Final

from telerehab.config.slave import SlaveConfig
from telerehab.data.signals import SignalTable
from telerehab.link.codec import encode
from telerehab.link.inbox import Inbox
from telerehab.link.messages import (
    FORCE_LIMIT_N,
    SCHEMA_VERSION,
    VELOCITY_LIMIT_M_S,
    CommandFlags,
    FeedbackFlags,
    FeedbackMsg,
)
from telerehab.link.receiver import LinkReceiver, LinkStats
from telerehab.passivity import SlavePassivity
from telerehab.robot.columns import SLAVE_COLUMNS
from telerehab.robot.safety import Limit
from telerehab.robot.station import SlaveStation, StationState
from telerehab.timing.clock import WallClock

_LOG = logging.getLogger(__name__)

_ENABLED: Final = int(CommandFlags.ENABLE)
_HOLD: Final = int(CommandFlags.HOLD)
# The feedback flags as plain ints: an IntFlag's | runs enum code, several µs a tick.
_SAFE_HOLD: Final = int(FeedbackFlags.SAFE_HOLD)
_LIMIT_ACTIVE: Final = int(FeedbackFlags.LIMIT_ACTIVE)
_PASSIVITY: Final = int(FeedbackFlags.PASSIVITY)
_RECORDING: Final = int(FeedbackFlags.RECORDING)
_FORCE_LIMIT: Final = int(Limit.FORCE)
_SPEED_LIMIT: Final = int(Limit.SPEED)


def _clip(value: float, limit: float) -> float:
    return limit if value > limit else -limit if value < -limit else value


class SlaveSide:
    """The slave's per-tick logic, independent of clock and transport.

    Each tick: the commands due are checked by the receiver; the watchdog decides whether the
    master is alive; the station ticks (tracking the master's velocity, or holding); the
    feedback message is built from the applied state.

    Args:
        cfg: the slave configuration.
        realtime: whether wall-clock delay statistics are meaningful (real-time clock).
        capacity_ticks: rows to allocate for the signal table.
        station: an existing station to drive (built from ``cfg`` if None).
    """

    def __init__(
        self,
        cfg: SlaveConfig,
        *,
        realtime: bool,
        capacity_ticks: int,
        station: SlaveStation | None = None,
    ) -> None:
        self.cfg = cfg
        self.station = station if station is not None else SlaveStation(cfg)
        self.dt_s = cfg.sim.timestep_s
        link = cfg.link
        self.session_id = link.session_id
        receiver = link.receiver(self.dt_s, cfg.safety.watchdog_timeout_s)
        self.inbox = Inbox(LinkReceiver.for_commands(receiver), realtime)
        self.epoch = secrets.randbits(62)
        self.table = SignalTable(SLAVE_COLUMNS, capacity_ticks)
        self.watchdog_timeout_s = cfg.safety.watchdog_timeout_s
        self.drift_gain_1_s = cfg.controller.tmkt_drift_gain_1_s
        # The master's velocity low-passed as it arrives (0 Hz: not filtered); see
        # controller.tmkt_master_filter_hz. Its state starts at the master's velocity at every
        # engagement.
        cut_hz = cfg.controller.tmkt_master_filter_hz
        self._master_filtered = cut_hz > 0.0
        self._master_alpha = 1.0 - math.exp(-2.0 * math.pi * cut_hz * self.dt_s)
        self._master_v_m_s = 0.0
        self._engaged = False
        self._offset_m = 0.0
        self._anchor_epoch: int | None = None
        self._resume_speed_m_s = cfg.controller.tmkt_resume_speed_m_s
        self._max_drift_m_s = cfg.passivity.max_drift_speed_m_s
        self._catching_up = False
        self._seq = 0
        self.holds = 0
        """Times the slave entered safe hold after having been engaged."""
        self.hold_events: list[tuple[float, str]] = []
        """(sim time [s], reason) of every hold entered and every resume."""
        self.last_state: StationState | None = None
        self.passivity = SlavePassivity(cfg.passivity, self.dt_s)
        """The passivity controller on the velocity command (it only observes when off)."""
        self._pc_on = cfg.passivity.enabled
        self._force_n = 0.0
        """The last raw wrist force [N]: the port power is accounted with it, not with the
        master's low-passed copy, so that no filter sits inside the observed channel."""
        self._guard = self.station.safety.monitor.acting
        wall = WallClock(cfg.clock.wall_clock_steps_s)
        self.wall_clock: WallClock | None = wall if wall.stepped else None
        """The stepped wall clock of a fault test (``clock.wall_clock_steps_s``), else None."""
        self.last_row: tuple[float, ...] = ()
        """The row appended to :attr:`table` by the last tick (in :data:`SLAVE_COLUMNS` order)."""
        self.recording = False
        """Set by a recorder while it records an episode: the feedback's RECORDING flag."""
        self.station.hold(True)

    @property
    def engaged(self) -> bool:
        """Whether the slave follows the master now (False: safe hold)."""
        return self._engaged

    def stats(self) -> LinkStats:
        """The command receiver's statistics."""
        return self.inbox.stats()

    def prepare(self) -> None:
        """Do the next tick's input-independent work now (:meth:`SlaveStation.prepare`).

        A loop calls it after sending this tick's feedback, while the next command is on its
        way; :meth:`step` does it itself when it was not called.
        """
        self.station.prepare()

    def step(self, tick: int, now_s: float, received: list[bytes]) -> bytes:
        """Run one tick.

        Args:
            tick: the loop tick.
            now_s: the clock's now (monotonic deadline [s] or tick × period).
            received: the command payloads due at this tick.

        Returns:
            The encoded feedback message of this tick.
        """
        wall = self.wall_clock
        wall_ns = time.time_ns() if wall is None else wall.now_ns(now_s)
        inbox = self.inbox
        cmd = inbox.take(received, tick, now_s, wall_ns)
        age_s = now_s - inbox.latest_time_s  # inbox.age_s(now_s), without the call
        alive = cmd is not None and age_s < self.watchdog_timeout_s
        wants = cmd is not None and cmd.flags & _ENABLED and not cmd.flags & _HOLD
        station = self.station
        if alive and wants and cmd is not None:
            if not self._engaged:
                if cmd.epoch == self._anchor_epoch and self._resume_speed_m_s > 0.0:
                    # The same master after an outage: keep its mapping; the drift term,
                    # capped below, brings the slave back to it without a jump or a lunge.
                    self._catching_up = True
                else:
                    # A new master: its position is taken relative to where the reference is
                    # now, whatever either side did before (no jump).
                    self._offset_m = station.s_ref_m - cmd.position_m
                    self._anchor_epoch = cmd.epoch
                self._engaged = True
                self._master_v_m_s = cmd.velocity_m_s  # the filter starts where the master is
                station.hold(False)
                self.hold_events.append((station.sim.time_s, "engaged"))
                if wall is not None:
                    wall.start_session(now_s)
                _LOG.info("slave engaged at t=%.3f s (epoch %d)", station.sim.time_s, cmd.epoch)
            # The drift term, bounded while catching up after an outage and always with TDPA
            # on (the PC's velocity cut lets the slave fall behind; when energy returns it
            # must not lunge); the TDPA bound takes precedence.
            correction = self.drift_gain_1_s * (cmd.position_m + self._offset_m - station.s_ref_m)
            cap = math.inf
            if self._catching_up:
                cap = self._resume_speed_m_s
                if -cap < correction < cap:
                    self._catching_up = False  # caught up: the plain drift term from here on
                    cap = math.inf
            if self._pc_on:
                cap = self._max_drift_m_s
            # The filter's lag counts against the cap as the drift term does: the slave moves
            # at most ``cap`` faster (or slower) than the master's raw velocity.
            v_master = cmd.velocity_m_s
            if self._master_filtered:
                v_filtered = self._master_v_m_s + self._master_alpha * (
                    v_master - self._master_v_m_s
                )
                self._master_v_m_s = v_filtered
                correction += v_filtered - v_master
            velocity_cmd = v_master + min(max(correction, -cap), cap)
            # The port is observed in both modes (the energies are in the report, and the sweep's
            # stability rule uses them); the PC acts only with TDPA on. F_s opposes positive
            # motion: minus the last measured force on the grip.
            self.passivity.port.receive(cmd.energy_in_j, cmd.energy_out_j)
            velocity_cmd = self.passivity.velocity(velocity_cmd, -self._force_n, False)
        else:
            if self._engaged:
                self._engaged = False
                station.hold(True)
                self.holds += 1
                reason = "watchdog" if not alive else "master asked"
                self.hold_events.append((station.sim.time_s, reason))
                _LOG.warning(
                    "slave safe hold at t=%.3f s (%s; last command %.1f ms ago)",
                    station.sim.time_s,
                    reason,
                    age_s * 1e3,
                )
            velocity_cmd = 0.0
        state = station.tick(velocity_cmd)  # velocity_cmd_m_s
        self.last_state = state
        # The port's power with the reference speed the safety layer let through.
        self.passivity.account(-self._force_n, state.sd_ref_m_s)
        self._force_n = state.force_n
        port = self.passivity.port
        guard = self._guard
        flags = 0
        if not self._engaged:
            flags |= _SAFE_HOLD
        if state.limits_active:
            flags |= _LIMIT_ACTIVE
        if self._pc_on:
            flags |= _PASSIVITY
        if self.recording:
            flags |= _RECORDING
        self.table.append(
            row := (
                float(tick),
                state.time_s,
                wall_ns * 1e-9,
                state.s_m,
                state.sd_m_s,
                state.s_ref_m,
                state.sd_ref_m_s,
                state.force_n,
                state.drawer_m,
                state.error_m,
                state.off_axis_m,
                cmd.position_m if cmd is not None else float("nan"),
                velocity_cmd,
                age_s if cmd is not None else float("nan"),
                0.0 if self._engaged else 1.0,
                1.0 if state.limits_active else 0.0,
                1.0 if guard[_FORCE_LIMIT] else 0.0,
                1.0 if guard[_SPEED_LIMIT] else 0.0,
                float(inbox.accepted),
                port.e_in_j,
                port.e_out_j,
                self.passivity.dissipated_j,
            )
        )
        self.last_row = row
        # Positional, in field order (keywords cost as much as the tuple itself).
        feedback = FeedbackMsg(
            SCHEMA_VERSION,
            self.session_id,
            self._seq,
            tick,  # sender_tick
            state.time_s,  # sender_time_s
            wall_ns,  # sender_wall_time_ns
            _clip(state.force_n, FORCE_LIMIT_N),  # force_n
            state.s_m,  # position_m
            _clip(state.sd_m_s, VELOCITY_LIMIT_M_S),  # velocity_m_s
            state.drawer_m,  # drawer_position_m
            port.e_in_j,
            port.e_out_j,
            flags,  # an int (the constants above)
            self.epoch,
        )
        self._seq += 1
        return encode(feedback)
