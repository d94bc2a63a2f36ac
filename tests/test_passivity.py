"""The passivity controllers keep each port's observed energy >= -E_tol and do not act when idle."""

from collections import deque

import numpy as np
import pytest

from telerehab.passivity import MasterPassivity, PassivityConfig, SlavePassivity

DT = 1e-3
E_TOL = PassivityConfig().energy_tolerance_j


def one_dof(delay_ticks: int, mode: str, seconds: float = 4.0, wall: bool = True) -> dict:
    """Master handle (0.5 kg) pushed by an operator spring towards 0.12 m; slave (2 kg) tracking
    the delayed master velocity with a stiff PD; a 10 kN/m wall at 0.1 m (or none)."""
    cfg = PassivityConfig(mode=mode)  # type: ignore[arg-type]
    mpc, spc = MasterPassivity(cfg, DT), SlavePassivity(cfg, DT)
    xm = vm = xs = vs = 0.0
    f_s = 0.0
    to_slave = deque([(0.0, 0.0, 0.0)] * delay_ticks)  # (v_m, E_in^M, E_out^M)
    to_master = deque([(0.0, 0.0, 0.0)] * delay_ticks)  # (F_s, E_in^S, E_out^S)
    obs_m, obs_s, xs_log, vmax = [], [], [], 0.0
    for _ in range(round(seconds / DT)):
        # Master: render the (delayed) slave force through the PC.
        f_fb, ein_s, eout_s = (
            to_master.popleft() if delay_ticks else (f_s, spc.port.e_in_j, spc.port.e_out_j)
        )
        mpc.port.receive(ein_s, eout_s)
        f_m = mpc.force(f_fb, vm)
        hand = 100.0 * (0.12 - xm) - 20.0 * vm
        vm += DT * (hand - f_m - 2.0 * vm) / 0.5
        xm += DT * vm
        to_slave.append((vm, mpc.port.e_in_j, mpc.port.e_out_j))
        # Slave: follow the (delayed) master velocity through the PC.
        v_md, ein_m, eout_m = to_slave.popleft() if delay_ticks else to_slave.pop()
        spc.port.receive(ein_m, eout_m)
        v_ref = spc.velocity(v_md, f_s)
        env = 1e4 * (xs - 0.1) + 30.0 * vs if wall and xs > 0.1 else 0.0
        u = 400.0 * (v_ref - vs)
        vs += DT * (u - env) / 2.0
        xs += DT * vs
        f_s = env
        to_master.append((f_s, spc.port.e_in_j, spc.port.e_out_j))
        xs_log.append(xs)
        obs_m.append(mpc.port.observed_j)
        obs_s.append(spc.port.observed_j)
        vmax = max(vmax, abs(vm), abs(vs))
    tail = np.array(xs_log[-round(1.0 / DT) :])
    return {
        "obs_m": np.array(obs_m),
        "obs_s": np.array(obs_s),
        "vmax": vmax,
        "xs": xs,
        "p2p": float(tail.max() - tail.min()),
        "mpc": mpc,
        "spc": spc,
    }


def test_without_passivity_control_the_delayed_stiff_contact_diverges() -> None:
    run = one_dof(delay_ticks=20, mode="off")
    assert run["p2p"] > 0.005  # m: still oscillating against the wall 3 s after contact


@pytest.mark.parametrize("delay_ticks", [5, 20, 100, 250])
def test_with_tdpa_each_port_keeps_non_negative_energy_and_stays_bounded(delay_ticks: int) -> None:
    run = one_dof(delay_ticks=delay_ticks, mode="tdpa")
    assert run["obs_m"].min() >= -E_TOL - 1e-12
    assert run["obs_s"].min() >= -E_TOL - 1e-12
    assert run["vmax"] < 1.0
    assert run["p2p"] < 0.001  # at rest against the wall
    assert run["xs"] == pytest.approx(0.1, abs=0.002)
    assert run["mpc"].dissipated_j + run["spc"].dissipated_j > 0.0


def test_with_zero_delay_and_no_contact_the_controllers_do_not_act() -> None:
    run = one_dof(delay_ticks=0, mode="tdpa", wall=False)
    assert run["mpc"].active_ticks == 0 and run["spc"].active_ticks == 0
    assert run["mpc"].dissipated_j == 0.0 and run["spc"].dissipated_j == 0.0


def test_off_mode_never_acts_and_only_observes() -> None:
    run = one_dof(delay_ticks=20, mode="off", seconds=0.5)
    assert run["mpc"].active_ticks == 0 and run["spc"].active_ticks == 0
    assert run["mpc"].port.e_in_j > 0.0
