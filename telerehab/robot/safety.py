"""The slave's safety layer: limits as data, enforced whatever the input, counted per episode."""

from __future__ import annotations

import logging
import math
import operator
from dataclasses import dataclass
from enum import IntEnum
from typing import Final

import numpy as np
from numpy.typing import NDArray

from telerehab.config.slave import SafetyConfig

F64 = NDArray[np.float64]
log = logging.getLogger(__name__)


class Limit(IntEnum):
    """Every limit the safety layer can apply (an int, so it indexes the monitor's lists)."""

    SPEED = 0
    ACCELERATION = 1
    WORKSPACE = 2
    FORCE = 3
    JOINT_POSITION = 4
    JOINT_VELOCITY = 5
    TORQUE = 6

    @property
    def label(self) -> str:
        """The limit's name as used in reports and logs."""
        return self.name.lower()


# The members as module constants: an enum member's attribute lookup costs ~0.1 µs, and the
# control tick names seven of them.
_SPEED: Final = Limit.SPEED
_ACCELERATION: Final = Limit.ACCELERATION
_WORKSPACE: Final = Limit.WORKSPACE
_FORCE: Final = Limit.FORCE
_JOINT_POSITION: Final = Limit.JOINT_POSITION
_JOINT_VELOCITY: Final = Limit.JOINT_VELOCITY
_TORQUE: Final = Limit.TORQUE
_lt, _gt = operator.lt, operator.gt


@dataclass(frozen=True, slots=True)
class LimitReport:
    """How often and how long one limit acted.

    Attributes:
        episodes: number of separate stretches in which the limit acted.
        ticks: total control ticks during which it acted.
    """

    episodes: int
    ticks: int


class LimitMonitor:
    """Counts limit activity per episode and logs each episode's start and end once.

    An episode lasts from the first tick a limit acts until it has not acted for
    ``release_ticks`` ticks in a row, so a limit that chatters tick to tick is one episode.

    Args:
        release_ticks: inactive ticks that end an episode.
    """

    def __init__(self, release_ticks: int = 100) -> None:
        self.release_ticks = release_ticks
        n = len(Limit)
        self._in_episode = [False] * n
        self._quiet = [0] * n
        self._episodes = [0] * n
        self._ticks = [0] * n
        self._acting_now = [False] * n

    def update(self, limit: Limit, active: bool, time_s: float) -> None:
        """Record whether ``limit`` acted this tick; log when an episode starts and ends."""
        self._acting_now[limit] = active
        if active:
            self._ticks[limit] += 1
            self._quiet[limit] = 0
            if not self._in_episode[limit]:
                self._in_episode[limit] = True
                self._episodes[limit] += 1
                log.warning("safety limit %s acting at t=%.3f s", limit.label, time_s)
        elif self._in_episode[limit]:
            self._quiet[limit] += 1
            if self._quiet[limit] >= self.release_ticks:
                self._in_episode[limit] = False
                log.info("safety limit %s released at t=%.3f s", limit.label, time_s)

    @property
    def acting(self) -> list[bool]:
        """Whether each limit acted at the last tick, indexed by :class:`Limit` (read only).

        The monitor's own list, not a copy: the slave records two of its entries every tick.
        """
        return self._acting_now

    def any_active(self) -> bool:
        """Whether any limit acted at the last tick."""
        return any(self._acting_now)

    def report(self) -> dict[str, LimitReport]:
        """Per-limit episode and tick counts, keyed by the limit's name."""
        return {k.label: LimitReport(self._episodes[k], self._ticks[k]) for k in Limit}


class SafetyLayer:
    """Enforces the configured limits on the task reference and on the joint torques.

    The reference is the desired grip position along the task axis, s_d [m], its rate ṡ_d [m/s]
    and acceleration s̈_d [m/s²]; the axis passes through ``origin_world_m`` along ``axis_world``.

    Args:
        cfg: the limits.
        origin_world_m: task line origin, shape (3,) [m].
        axis_world: unit task axis (drawer opening direction), shape (3,).
        stiffness_n_m: the impedance stiffness K_d along the axis [N/m], to bound the spring force.
        torque_limit_nm: per-joint torque limits, shape (7,) [N·m].
        joint_lower_rad: lower joint limits, shape (7,) [rad].
        joint_upper_rad: upper joint limits, shape (7,) [rad].
        joint_speed_rad_s: rated joint speeds, shape (7,) [rad/s].
        dt_s: control period [s].
    """

    def __init__(
        self,
        cfg: SafetyConfig,
        origin_world_m: F64,
        axis_world: F64,
        stiffness_n_m: float,
        torque_limit_nm: F64,
        joint_lower_rad: F64,
        joint_upper_rad: F64,
        joint_speed_rad_s: F64,
        dt_s: float,
    ) -> None:
        self.cfg = cfg
        self.dt_s = dt_s
        self._sd_prev = 0.0
        self.monitor = LimitMonitor()
        box_lo, box_hi = _line_box_interval(
            origin_world_m,
            axis_world,
            np.array(cfg.workspace_min_m, dtype=float),
            np.array(cfg.workspace_max_m, dtype=float),
        )
        self.s_min_m = max(box_lo, cfg.axis_range_m[0])
        self.s_max_m = min(box_hi, cfg.axis_range_m[1])
        # The reference spring K_d·|s − s_d| may reach 80 % of the force limit; the remaining
        # 20 % is headroom for damping and transients.
        self.max_offset_m = 0.8 * cfg.max_force_n / stiffness_n_m if stiffness_n_m > 0 else np.inf
        self.torque_limit_nm = torque_limit_nm * cfg.torque_scale
        self.q_lo = joint_lower_rad + cfg.joint_margin_rad
        self.q_hi = joint_upper_rad - cfg.joint_margin_rad
        self.qd_max = joint_speed_rad_s * cfg.joint_velocity_scale
        # The same limits as lists of floats, for the per-tick checks: comparing seven Python
        # floats is several times cheaper than the numpy comparisons and reductions, and exact.
        self._q_lo_list: list[float] = self.q_lo.tolist()
        self._q_hi_list: list[float] = self.q_hi.tolist()
        self._qd_max_list: list[float] = self.qd_max.tolist()
        self._torque_limit_list: list[float] = self.torque_limit_nm.tolist()

    def limit_reference(
        self, s_m: float, s_d_m: float, sd_d_m_s: float, sdd_d_m_s2: float, f_axis_n: float,
        time_s: float, integrate: bool = False,
    ) -> tuple[float, float, float]:
        """Clamp a task reference to the speed, workspace and force limits.

        Args:
            s_m: measured grip position along the axis [m].
            s_d_m: requested reference position [m]; with ``integrate`` the previous applied
                reference, advanced here by the limited speed times the period.
            sd_d_m_s: requested reference speed [m/s].
            sdd_d_m_s2: requested reference acceleration [m/s²].
            f_axis_n: measured interaction force along the axis [N].
            time_s: for the log.
            integrate: the reference position follows from the (limited) speed.

        Returns:
            The applied (s_d [m], ṡ_d [m/s], s̈_d [m/s²]).
        """
        cfg = self.cfg
        mon = self.monitor
        # A limit that does not act and has no open episode only needs its flag cleared: that is
        # all LimitMonitor.update does then, without the call (the control tick makes seven).
        acting, in_episode = mon._acting_now, mon._in_episode
        v_max = cfg.max_speed_m_s
        speed_hit = abs(sd_d_m_s) > v_max
        if speed_hit:
            sd_d_m_s = min(max(sd_d_m_s, -v_max), v_max)  # clip to [−v_max, v_max]
            sdd_d_m_s2 = 0.0
        if speed_hit or in_episode[_SPEED]:
            mon.update(_SPEED, speed_hit, time_s)
        else:
            acting[_SPEED] = False
        # Acceleration: the reference speed may change by at most a_max·dt per tick.
        dv_max = cfg.max_accel_m_s2 * self.dt_s
        dv = sd_d_m_s - self._sd_prev
        accel_hit = abs(dv) > dv_max * (1.0 + 1e-9)
        if accel_hit:
            sd_d_m_s = self._sd_prev + (dv_max if dv > 0.0 else -dv_max)
            sdd_d_m_s2 = (sd_d_m_s - self._sd_prev) / self.dt_s
        if accel_hit or in_episode[_ACCELERATION]:
            mon.update(_ACCELERATION, accel_hit, time_s)
        else:
            acting[_ACCELERATION] = False

        if integrate:
            s_d_m += sd_d_m_s * self.dt_s
        # Braking towards the soft limits: |ṡ_d| ≤ √(2·a·d) + v_contact, d the distance left.
        s_min, s_max = self.s_min_m, self.s_max_m
        if sd_d_m_s > 0.0:
            d_left = max(s_max - s_d_m, 0.0)
        else:
            d_left = max(s_d_m - s_min, 0.0)
        v_cap = math.sqrt(2.0 * cfg.approach_accel_m_s2 * d_left) + cfg.contact_speed_m_s
        outside = s_d_m < s_min or s_d_m > s_max
        too_fast = abs(sd_d_m_s) > v_cap
        ws_hit = outside or too_fast
        if too_fast:
            # sign(ṡ_d)·v_cap (ṡ_d ≠ 0 here, as |ṡ_d| > v_cap ≥ 0)
            sd_d_m_s = v_cap if sd_d_m_s > 0.0 else -v_cap
            sdd_d_m_s2 = 0.0
        if outside:
            s_d_m = min(max(s_d_m, s_min), s_max)
            sd_d_m_s = 0.0
            sdd_d_m_s2 = 0.0
        if ws_hit or in_episode[_WORKSPACE]:
            mon.update(_WORKSPACE, ws_hit, time_s)
        else:
            acting[_WORKSPACE] = False

        offset = s_d_m - s_m
        # Force limit: the reference may not run ahead of the grip by more than the spring
        # allows, nor keep moving into a measured force that is already at the limit.
        pushing = f_axis_n * sd_d_m_s < 0.0 and abs(f_axis_n) > 0.8 * cfg.max_force_n
        max_offset = self.max_offset_m
        too_far = abs(offset) > max_offset
        force_hit = too_far or pushing
        if force_hit:
            if too_far:
                # s + sign(offset)·max_offset (offset ≠ 0 here)
                s_d_m = s_m + (max_offset if offset > 0.0 else -max_offset)
            if pushing or offset * sd_d_m_s > 0.0:
                sd_d_m_s = 0.0
                sdd_d_m_s2 = 0.0
        if force_hit or in_episode[_FORCE]:
            mon.update(_FORCE, force_hit, time_s)
        else:
            acting[_FORCE] = False
        self._sd_prev = sd_d_m_s
        return s_d_m, sd_d_m_s, sdd_d_m_s2

    def reset(self, sd_m_s: float = 0.0) -> None:
        """Forget the reference history (the last applied speed becomes ``sd_m_s``)."""
        self._sd_prev = sd_m_s

    def joint_guard_accel(self, q: F64, qd: F64, out: F64, time_s: float) -> bool:
        """Add joint-space accelerations that push back near joint limits and brake overspeed.

        Args:
            q: joint positions (7,) [rad].
            qd: joint velocities (7,) [rad/s].
            out: joint acceleration command (7,) [rad/s²], modified in place.
            time_s: for the log.

        Returns:
            Whether anything was added to ``out`` (a position or a velocity limit was crossed).
        """
        # The checks in plain floats (exactly the array comparisons, and cheaper on 7 values);
        # the walls and the brake below are evaluated only when a limit is crossed.
        mon = self.monitor
        acting, in_episode = mon._acting_now, mon._in_episode  # as in limit_reference
        q_list = q.tolist()
        pos_hit = any(map(_lt, q_list, self._q_lo_list)) or any(map(_gt, q_list, self._q_hi_list))
        if pos_hit:
            q_lo, q_hi = self.q_lo, self.q_hi
            # A stiff, damped virtual wall at the margin (400 rad/s² per rad, ζ = 1).
            below = q < q_lo
            above = q > q_hi
            out += np.where(below, 400.0 * (q_lo - q) - 40.0 * np.minimum(qd, 0.0), 0.0)
            out += np.where(above, 400.0 * (q_hi - q) - 40.0 * np.maximum(qd, 0.0), 0.0)
        if pos_hit or in_episode[_JOINT_POSITION]:
            mon.update(_JOINT_POSITION, pos_hit, time_s)
        else:
            acting[_JOINT_POSITION] = False
        vel_hit = any(map(_gt, map(abs, qd.tolist()), self._qd_max_list))  # any |q̇_i| > q̇_max,i
        if vel_hit:
            excess = np.maximum(np.abs(qd) - self.qd_max, 0.0)
            out -= 100.0 * np.sign(qd) * excess
        if vel_hit or in_episode[_JOINT_VELOCITY]:
            mon.update(_JOINT_VELOCITY, vel_hit, time_s)
        else:
            acting[_JOINT_VELOCITY] = False
        return pos_hit or vel_hit

    def saturate_torque(self, tau: F64, time_s: float) -> bool:
        """Clip joint torques to the limits in place; returns whether any was clipped."""
        hit = any(map(_gt, map(abs, tau.tolist()), self._torque_limit_list))  # any |τ_i| > τ_max,i
        if hit:
            np.clip(tau, -self.torque_limit_nm, self.torque_limit_nm, out=tau)
        mon = self.monitor
        if hit or mon._in_episode[_TORQUE]:  # as in limit_reference
            mon.update(_TORQUE, hit, time_s)
        else:
            mon._acting_now[_TORQUE] = False
        return hit


def _line_box_interval(
    origin: F64, axis: F64, lo: F64, hi: F64
) -> tuple[float, float]:
    """The interval of s for which origin + s·axis lies inside the box [lo, hi] (slab method)."""
    s_lo, s_hi = -np.inf, np.inf
    for i in range(3):
        if abs(axis[i]) < 1e-12:
            if not lo[i] <= origin[i] <= hi[i]:
                return 0.0, 0.0
            continue
        a = (lo[i] - origin[i]) / axis[i]
        b = (hi[i] - origin[i]) / axis[i]
        s_lo = max(s_lo, min(a, b))
        s_hi = min(s_hi, max(a, b))
    if s_lo > s_hi:
        return 0.0, 0.0
    return float(s_lo), float(s_hi)
