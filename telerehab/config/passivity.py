"""The time-domain passivity section shared by the master's and the slave's configuration."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from telerehab.validation import bounded, check_fields

PassivityMode = Literal["off", "off_damped", "tdpa"]


@dataclass(frozen=True, slots=True)
class PassivityConfig:
    """Time-domain passivity settings (identical on both sides).

    Attributes:
        mode: ``off`` (direct force reflection as is), ``off_damped`` (the same with the
            master-port damper ``injection_damping_n_s_m`` of TDPA but no passivity
            controllers: the ablation that separates "TDPA stabilises" from "damping
            stabilises") or ``tdpa``.
        energy_tolerance_j: E_tol [J], the stated tolerance on each port's observed energy.
        max_damping_n_s_m: largest damping the master PC adds [N·s/m].
        velocity_deadband_m_s: below this |v_m| the master PC does not act [m/s].
        min_force_n: below this |F_s| the slave PC does not divide by it [N] (it stops the
            motion instead when energy is short).
        energy_use_time_s: τ: when energy is short, a PC lets out at most (what is left)/τ per
            second [s], in (0, 10]; at least the control period for the passivity guarantee.
        max_drift_speed_m_s: with TDPA on, the slave's drift compensation adds at most this
            speed [m/s] (it catches up with the master without lunging when energy returns).
        injection_damping_n_s_m: with ``tdpa`` or ``off_damped``, a damper b inside the network
            at the master port:
            the handle feels F_sd + b·v_m, putting b·v_m² into the network [N·s/m], in
            [0, 1e4]. Why: docs/config.md.
    """

    mode: PassivityMode = "off"
    energy_tolerance_j: float = bounded(1e-3, ge=0.0, le=1.0)
    max_damping_n_s_m: float = bounded(500.0, gt=0.0, le=1e5)
    velocity_deadband_m_s: float = bounded(1e-3, gt=0.0, le=1.0)
    min_force_n: float = bounded(0.05, gt=0.0, le=100.0)
    energy_use_time_s: float = bounded(0.05, gt=0.0, le=10.0)
    max_drift_speed_m_s: float = bounded(0.03, ge=0.0, le=1.0)
    injection_damping_n_s_m: float = bounded(40.0, ge=0.0, le=1e4)

    def __post_init__(self) -> None:
        check_fields(self)

    @property
    def enabled(self) -> bool:
        """Whether the passivity controllers act."""
        return self.mode == "tdpa"

    @property
    def damped(self) -> bool:
        """Whether the master port has the damper ``injection_damping_n_s_m``."""
        return self.mode != "off"
