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

- slave (admittance-type PC on the velocity): with v_md the desired velocity and F_s the force
  (the raw last measurement: no filter inside the observed port), when the tentative output
  power F_s·v_md exceeds (E_in^M(k − D_f) − E_out^S(k−1) + E_tol)/τ, v_ref = that allowed
  power / F_s;
- master (impedance-type PC, a variable damper): when −F_sd·v_m exceeds
  (E_in^S(k − D_b) − E_out^M(k−1) + E_tol)/τ, F_m = F_sd + α v_m with α the damping that brings
  the output power down to the allowed one, clamped to ``max_damping_n_s_m`` but always allowed
  to reach F_m = 0 (no energy out); below the velocity dead-band the force is cut to 0 instead.

Spending at most the share ΔT/τ of the energy left per tick (τ = ``energy_use_time_s`` ≥ ΔT)
keeps E_out ≤ E_in(other) + E_tol at every tick, like the classic one-tick rule
(references.md §3, which is the case τ = ΔT), but fades the output out smoothly instead of
switching it on and off every tick (docs/design.md, "Passivity").

E_tol (``energy_tolerance_j``) is the stated tolerance: the observed energy of each port,
E_obs = E_in(other, delayed) − E_out(own), is kept ≥ −E_tol; it also keeps the controllers
from acting on round-off-sized deficits in free motion. The velocity cut makes the slave drift
from the master; the slave's drift compensation (``tmkt_drift_gain_1_s``) brings it back as the
energy allows.
"""

from __future__ import annotations

from telerehab.config.passivity import PassivityConfig, PassivityMode

__all__ = ["MasterPassivity", "PassivityConfig", "PassivityMode", "PortObserver", "SlavePassivity"]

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

    def velocity(self, v_md_m_s: float, force_opposing_n: float, account: bool = True) -> float:
        """The velocity command after the PC, from the desired one and F_s [m/s].

        Args:
            v_md_m_s: v_md, the velocity the master asks for (with drift compensation) [m/s].
            force_opposing_n: F_s, the force opposing positive motion at the slave (the last
                measurement) [N].
            account: add this tick's port power with v_ref; False when the caller accounts the
                velocity actually applied (after the safety layer) with :meth:`account`.

        Returns:
            v_ref (equal to v_md when the energy suffices).
        """
        cfg, port = self.cfg, self.port
        dt = port.dt_s
        out_power = force_opposing_n * v_md_m_s
        v_ref = v_md_m_s
        if cfg.enabled and out_power > 0.0:
            # Spend at most the share dt/τ of what is left this tick: the velocity fades out
            # smoothly as the budget runs low instead of switching on and off every tick.
            left = port.peer_in_j - port.e_out_j + cfg.energy_tolerance_j
            allowed_w = max(left, 0.0) / cfg.energy_use_time_s
            if out_power > allowed_w:
                v_ref = allowed_w / force_opposing_n
                self.active_ticks += 1
                self.dissipated_j += dt * (out_power - allowed_w)
        if account:
            port.add(-force_opposing_n * v_ref)
        return v_ref

    def account(self, force_opposing_n: float, v_applied_m_s: float) -> None:
        """Add this tick's port power with the velocity the slave's reference really moved at.

        The safety layer may slow or stop the reference (speed, workspace and force limits):
        the network then delivers only F_s times what was applied, not what was asked for.
        """
        self.port.add(-force_opposing_n * v_applied_m_s)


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
            left = port.peer_in_j - port.e_out_j + cfg.energy_tolerance_j
            allowed_w = max(left, 0.0) / cfg.energy_use_time_s
            if out_power > allowed_w:
                if abs(v_m_m_s) < cfg.velocity_deadband_m_s:
                    # Too slow for a damper (α would divide by ~0): render nothing instead.
                    f_m = 0.0
                else:
                    # The damper that brings the power out down to what is allowed, clamped,
                    # but always allowed to cancel the force (α_zero: F_m = 0, no energy out).
                    alpha_zero = -f_sd_n / v_m_m_s
                    alpha = min((out_power - allowed_w) / (v_m_m_s * v_m_m_s),
                                max(cfg.max_damping_n_s_m, alpha_zero))
                    f_m = f_sd_n + alpha * v_m_m_s
                    self.damping_n_s_m = alpha
                self.active_ticks += 1
                self.dissipated_j += dt * (out_power + f_m * v_m_m_s)
        port.add(f_m * v_m_m_s)
        return f_m
