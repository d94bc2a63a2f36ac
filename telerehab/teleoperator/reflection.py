"""Direct force reflection (seed 003 Fig. 5b): scaled F_e to the handle, scaled motion to the slave.

Sign convention (the same on both sides): F_e is the force the environment (drawer, patient,
therapist's hand in RMKT) applies to the slave's end-effector along the task axis, positive along
the drawer's opening direction, as the slave's wrist sensor reports it. The master handle feels
that force: rendered = force_scale × F_e. Positions are displacements along the same axis.
"""

from __future__ import annotations

import math

from telerehab.config.master import ReflectionConfig
from telerehab.errors import ConfigError


class ForceReflection:
    """Scales forces slave → master and motion master → slave.

    x_s = k_p·(x_m − x_m0), ẋ_s = k_p·ẋ_m, F_render = k_f·F_e, with k_p = ``position_scale``,
    k_f = ``force_scale`` and x_m0 the master's start.

    Args:
        cfg: the scaling factors (validated positive and bounded).
        master_origin_m: the master handle position that maps to the slave's start, in [m].

    Raises:
        ConfigError: ``master_origin_m`` is not finite.
    """

    def __init__(self, cfg: ReflectionConfig, master_origin_m: float = 0.0) -> None:
        self.cfg = cfg
        self._kf = cfg.force_scale
        self._kp = cfg.position_scale
        self.reset(master_origin_m)

    def reset(self, master_origin_m: float) -> None:
        """Set the master position that maps to slave displacement 0, in [m].

        Raises:
            ConfigError: the position is not finite.
        """
        if not math.isfinite(master_origin_m):
            raise ConfigError(f"master_origin_m = {master_origin_m!r}: must be finite")
        self.master_origin_m = float(master_origin_m)

    def render_n(self, force_e_n: float) -> float:
        """The force to render on the master handle [N] for a slave-side F_e [N]."""
        return self._kf * force_e_n

    def to_slave_position_m(self, master_x_m: float) -> float:
        """Slave (task) displacement [m] for a master handle position [m]."""
        return self._kp * (master_x_m - self.master_origin_m)

    def to_slave_velocity_m_s(self, master_v_m_s: float) -> float:
        """Slave (task) velocity [m/s] for a master handle velocity [m/s]."""
        return self._kp * master_v_m_s

    def to_master_position_m(self, slave_x_m: float) -> float:
        """Master handle position [m] that corresponds to a slave displacement [m]."""
        return self.master_origin_m + slave_x_m / self._kp
