"""An HD2-like haptic master along the task axis: handle mass, damping, friction, stops, motors."""

from __future__ import annotations

import math
from typing import NamedTuple

from telerehab.config.master import DeviceConfig, device_stability_problem
from telerehab.errors import ConfigError


class DeviceState(NamedTuple):
    """The handle after one step, with what was actually applied to it.

    An immutable named tuple (one is built per step; a tuple is cheaper than a dataclass).

    Attributes:
        position_m: handle position along the task axis in [m] (device coordinates).
        velocity_m_s: handle velocity in [m/s].
        acceleration_m_s2: mean acceleration over the step just taken in [m/s²].
        rendered_force_n: the motor force applied this step, after the force limit and the
            speed stop, in [N] (positive along the opening direction).
        wall_force_n: the hardware stop's force on the handle in [N] (0 inside the workspace).
        saturated: whether the requested feedback force was clipped to the force limit.
    """

    position_m: float
    velocity_m_s: float
    acceleration_m_s2: float
    rendered_force_n: float
    wall_force_n: float
    saturated: bool


class HapticDevice:
    """One task axis of the haptic master, integrated with semi-implicit Euler.

    m·ẍ = F_hand + F_motor + F_wall − b·ẋ − F_c·sign(ẋ), where F_motor is the requested feedback
    force clipped to ±``max_force_n`` (and 0 while |ẋ| exceeds the speed stop), F_wall the
    unilateral spring–damper of the hardware stops. The viscous term is implicit and the Coulomb
    term a velocity projection (it stops the handle instead of reversing it, so the handle
    sticks while |F| < F_c), then x += dt·ẋ with the new velocity. State is plain floats.

    Args:
        cfg: the device parameters.
        dt_s: integration period in [s].

    Raises:
        ConfigError: ``dt_s`` not positive, or the stops would be unstable at that period.

    Attributes:
        ticks: steps taken since the last reset.
        saturated_ticks: steps in which the requested feedback force exceeded the force limit.
        overspeed_ticks: steps in which the speed stop switched the motors off.
        wall_ticks: steps in which the handle was against a hardware stop.
    """

    def __init__(self, cfg: DeviceConfig, dt_s: float) -> None:
        if not (math.isfinite(dt_s) and dt_s > 0.0):
            raise ConfigError(f"dt_s = {dt_s!r}: must be a finite number > 0")
        problem = device_stability_problem(cfg, dt_s)
        if problem is not None:
            raise ConfigError(problem)
        self.cfg = cfg
        self.dt_s = dt_s
        self._inv_m = 1.0 / cfg.moving_mass_kg
        self._damp_div = 1.0 + dt_s * cfg.damping_n_s_m * self._inv_m
        self._friction_dv = cfg.coulomb_friction_n * dt_s * self._inv_m
        self._lo_m, self._hi_m = cfg.workspace_m
        self.reset()

    def reset(self, position_m: float | None = None) -> None:
        """Put the handle at rest at ``position_m`` [m] (default: the home position); clear counts.

        Raises:
            ConfigError: the position lies outside the workspace.
        """
        x = self.cfg.home_position_m if position_m is None else float(position_m)
        if not self._lo_m <= x <= self._hi_m:
            raise ConfigError(
                f"position_m = {position_m!r}: must lie in workspace_m = {self.cfg.workspace_m!r}"
            )
        self._x_m = x
        self._v_m_s = 0.0
        self.ticks = 0
        self.saturated_ticks = 0
        self.overspeed_ticks = 0
        self.wall_ticks = 0

    @property
    def position_m(self) -> float:
        """Handle position along the axis in [m]."""
        return self._x_m

    @property
    def velocity_m_s(self) -> float:
        """Handle velocity along the axis in [m/s]."""
        return self._v_m_s

    def step(self, hand_force_n: float, rendered_force_n: float) -> DeviceState:
        """Advance one period under the operator's hand and the requested feedback force.

        Args:
            hand_force_n: the operator's force on the handle along the axis in [N].
            rendered_force_n: the feedback force asked of the motors in [N] (clipped here).

        Returns:
            The new state and what was applied.

        Raises:
            ValueError: a force is NaN or infinite.
        """
        if not (math.isfinite(hand_force_n) and math.isfinite(rendered_force_n)):
            raise ValueError(
                f"forces must be finite: hand_force_n = {hand_force_n!r}, "
                f"rendered_force_n = {rendered_force_n!r}"
            )
        cfg, dt = self.cfg, self.dt_s
        x, v = self._x_m, self._v_m_s
        limit = cfg.max_force_n
        saturated = abs(rendered_force_n) > limit
        # clip to ±limit (as max(−limit, min(limit, F)) for finite F, without the two calls)
        motor = (
            limit
            if rendered_force_n > limit
            else (-limit if rendered_force_n < -limit else rendered_force_n)
        )
        if saturated:
            self.saturated_ticks += 1
        if abs(v) > cfg.max_speed_m_s:
            motor = 0.0
            self.overspeed_ticks += 1
        wall = 0.0
        if x < self._lo_m:
            wall = max(0.0, cfg.wall_stiffness_n_m * (self._lo_m - x) - cfg.wall_damping_n_s_m * v)
        elif x > self._hi_m:
            wall = min(0.0, cfg.wall_stiffness_n_m * (self._hi_m - x) - cfg.wall_damping_n_s_m * v)
        if wall != 0.0:
            self.wall_ticks += 1
        # v⁺ = (v + dt·F/m) / (1 + dt·b/m)   (implicit viscous damping)
        v_free = (v + dt * (hand_force_n + motor + wall) * self._inv_m) / self._damp_div
        dv = self._friction_dv  # largest speed change dry friction can cause in one step
        if v_free > dv:
            v_new = v_free - dv
        elif v_free < -dv:
            v_new = v_free + dv
        else:
            v_new = 0.0
        x_new = self._x_m = x + dt * v_new
        self._v_m_s = v_new
        self.ticks += 1
        # Positional, in field order (position, velocity, acceleration, rendered, wall,
        # saturated): keywords cost a third of the construction.
        return DeviceState(x_new, v_new, (v_new - v) / dt, motor, wall, saturated)
