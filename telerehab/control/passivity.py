"""Time-domain passivity (TDPA on a TDPN) for the two-channel velocity–force teleoperator.

Sign conventions (references.md §3), along the task axis, positive = opening:

- master port: the operator moves the handle at v_m against the reflected force F_m (positive
  when it opposes positive motion; the device renders −F_m). Power into the network
  P_M = F_m·v_m.
- slave port: the network commands v_ref to the slave, which meets the force F_s (positive
  when it opposes positive motion; the wrist measures −F_s). Power into the network
  P_S = −F_s·v_ref.

Each side keeps E_in += ΔT·max(P, 0) and E_out += ΔT·max(−P, 0), sends them with its data, and
keeps the largest it has received from the other side (energies only grow, so a late or
duplicated packet never lowers them). The network is passive when what comes out at each port
never exceeds what went in at the other (delayed):

- slave (admittance-type PC on the velocity): W_S = E_in^M(k − D_f) − [E_out^S(k−1) +
  ΔT·max(F_s·v_md, 0)]; if W_S < −E_tol, v_ref = v_md + (W_S + E_tol)/(ΔT·F_s), i.e. the
  velocity command is cut back so that E_out^S ≤ E_in^M + E_tol;
- master (impedance-type PC, a variable damper): W_M = E_in^S(k − D_b) − [E_out^M(k−1) +
  ΔT·max(−F_sd·v_m, 0)]; if W_M < −E_tol, F_m = F_sd + α v_m with α = −(W_M + E_tol)/(ΔT·v_m²),
  clamped to ``max_damping_n_s_m`` but always allowed to reach F_m = 0 (no energy out); below
  the velocity dead-band the force is cut to 0 instead.

E_tol (``energy_tolerance_j``) is the stated tolerance: the observed energy of each port,
E_obs = E_in(other, delayed) − E_out(own), is kept ≥ −E_tol; it also keeps the controllers
from acting on round-off-sized deficits in free motion. The velocity cut makes the slave drift
from the master; the slave's drift compensation (``tmkt_drift_gain_1_s``) brings it back as the
energy allows.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from telerehab.config.loader import bounded, check_bounds

PassivityMode = Literal["off", "tdpa"]


@dataclass(frozen=True, slots=True)
class PassivityConfig:
    """Time-domain passivity settings (identical on both sides).

    Attributes:
        mode: ``off`` (direct force reflection as is) or ``tdpa``.
        energy_tolerance_j: E_tol [J], the stated tolerance on each port's observed energy.
        max_damping_n_s_m: largest damping the master PC adds [N·s/m].
        velocity_deadband_m_s: below this |v_m| the master PC does not act [m/s].
        min_force_n: below this |F_s| the slave PC does not divide by it [N] (it stops the
            motion instead when energy is short).
    """

    mode: PassivityMode = "off"
    energy_tolerance_j: float = bounded(1e-3, ge=0.0, le=1.0)
    max_damping_n_s_m: float = bounded(500.0, gt=0.0, le=1e5)
    velocity_deadband_m_s: float = bounded(1e-3, gt=0.0, le=1.0)
    min_force_n: float = bounded(0.05, gt=0.0, le=100.0)

    def __post_init__(self) -> None:
        check_bounds(self)
        if self.mode not in ("off", "tdpa"):
            from telerehab.errors import ConfigError

            raise ConfigError(f"passivity.mode = {self.mode!r}; available: off, tdpa")

    @property
    def enabled(self) -> bool:
        """Whether the passivity controllers act."""
        return self.mode == "tdpa"


class PortObserver:
    """Energy in and out of the network at one port, and the most received from the other."""

    __slots__ = ("dt_s", "e_in_j", "e_out_j", "peer_in_j", "peer_out_j")

    def __init__(self, dt_s: float) -> None:
        self.dt_s = dt_s
        self.e_in_j = 0.0
        self.e_out_j = 0.0
        self.peer_in_j = 0.0
        self.peer_out_j = 0.0

    def receive(self, peer_in_j: float, peer_out_j: float) -> None:
        """Take the other side's energies from a message (keeps the largest seen)."""
        if peer_in_j > self.peer_in_j:
            self.peer_in_j = peer_in_j
        if peer_out_j > self.peer_out_j:
            self.peer_out_j = peer_out_j

    def add(self, power_in_w: float) -> None:
        """Account one sample of power flowing into the network at this port [W]."""
        if power_in_w > 0.0:
            self.e_in_j += self.dt_s * power_in_w
        else:
            self.e_out_j -= self.dt_s * power_in_w

    @property
    def observed_j(self) -> float:
        """E_in of the other side (as received) minus E_out of this one [J]."""
        return self.peer_in_j - self.e_out_j


class SlavePassivity:
    """The slave's admittance-type passivity controller on the velocity command.

    Args:
        cfg: the settings.
        dt_s: control period [s].
    """

    def __init__(self, cfg: PassivityConfig, dt_s: float) -> None:
        self.cfg = cfg
        self.port = PortObserver(dt_s)
        self.dissipated_j = 0.0
        self.active_ticks = 0

    def velocity(self, v_md_m_s: float, force_opposing_n: float) -> float:
        """The velocity command after the PC, from the desired one and F_s [m/s].

        Args:
            v_md_m_s: v_md, the velocity the master asks for (with drift compensation) [m/s].
            force_opposing_n: F_s, the force opposing positive motion at the slave (the last
                measurement) [N].

        Returns:
            v_ref (equal to v_md when the energy suffices).
        """
        cfg, port = self.cfg, self.port
        dt = port.dt_s
        out_power = force_opposing_n * v_md_m_s
        v_ref = v_md_m_s
        if cfg.enabled and out_power > 0.0:
            w = port.peer_in_j - (port.e_out_j + dt * out_power) + cfg.energy_tolerance_j
            if w < 0.0:
                f = force_opposing_n
                if abs(f) >= cfg.min_force_n:
                    v_ref = v_md_m_s + w / (dt * f)
                else:
                    v_ref = 0.0
                self.active_ticks += 1
                self.dissipated_j += dt * (out_power - f * v_ref)
        port.add(-force_opposing_n * v_ref)
        return v_ref


class MasterPassivity:
    """The master's impedance-type passivity controller: a variable damper on the force.

    Args:
        cfg: the settings.
        dt_s: control period [s].
    """

    def __init__(self, cfg: PassivityConfig, dt_s: float) -> None:
        self.cfg = cfg
        self.port = PortObserver(dt_s)
        self.dissipated_j = 0.0
        self.active_ticks = 0
        self.damping_n_s_m = 0.0

    def force(self, f_sd_n: float, v_m_m_s: float) -> float:
        """The reflected force F_m after the PC, from the desired one and v_m [N].

        Args:
            f_sd_n: F_sd, the reflected force to render, positive opposing positive motion [N].
            v_m_m_s: the handle velocity (in the slave's scale) [m/s].

        Returns:
            F_m (equal to F_sd when the energy suffices).
        """
        cfg, port = self.cfg, self.port
        dt = port.dt_s
        out_power = -f_sd_n * v_m_m_s
        f_m = f_sd_n
        self.damping_n_s_m = 0.0
        if cfg.enabled and out_power > 0.0:
            w = port.peer_in_j - (port.e_out_j + dt * out_power) + cfg.energy_tolerance_j
            if w < 0.0:
                v2 = v_m_m_s * v_m_m_s
                if abs(v_m_m_s) < cfg.velocity_deadband_m_s:
                    # Too slow for a damper (α would divide by ~0): render nothing instead.
                    f_m = 0.0
                else:
                    # The damper needed, clamped, but always allowed to cancel the force
                    # (α_zero gives F_m = 0, i.e. no energy out at all).
                    alpha_zero = -f_sd_n / v_m_m_s
                    alpha = min(-w / (dt * v2), max(cfg.max_damping_n_s_m, alpha_zero))
                    f_m = f_sd_n + alpha * v_m_m_s
                    self.damping_n_s_m = alpha
                self.active_ticks += 1
                self.dissipated_j += dt * (out_power + f_m * v_m_m_s)
        port.add(f_m * v_m_m_s)
        return f_m
