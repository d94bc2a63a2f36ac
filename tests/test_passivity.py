"""The passivity controllers stop a delayed stiff contact from creating energy, judged from the
raw forces and velocities at both ports (not from the controllers' own observers), and do not act
when idle."""

from collections import deque

import numpy as np
import pytest

from telerehab.experiments.stability import TrialSignals, energy_generated_j, judge
from telerehab.passivity import MasterPassivity, PassivityConfig, SlavePassivity

DT = 1e-3


def one_dof(delay_ticks: int, mode: str, seconds: float = 4.0, wall: bool = True) -> dict:
    """Master handle (0.5 kg) pushed by an operator spring towards 0.12 m; slave (2 kg) tracking
    the delayed master velocity with a stiff PD; a 10 kN/m wall at 0.1 m (or none)."""
    cfg = PassivityConfig(mode=mode)  # type: ignore[arg-type]
    mpc, spc = MasterPassivity(cfg, DT), SlavePassivity(cfg, DT)
    xm = vm = xs = vs = 0.0
    f_s = 0.0
    to_slave = deque([(0.0, 0.0, 0.0)] * delay_ticks)  # (v_m, E_in^M, E_out^M)
    to_master = deque([(0.0, 0.0, 0.0)] * delay_ticks)  # (F_s, E_in^S, E_out^S)
    raw, xs_log, vmax = [], [], 0.0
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
        # The raw port signals: the wall's force on the slave and its velocity; the force the
        # master applies to the handle (−F_m) and the handle's velocity.
        raw.append((-env, vs, -f_m, vm))
        vmax = max(vmax, abs(vm), abs(vs))
    tail = np.array(xs_log[-round(1.0 / DT) :])
    sig = np.array(raw)
    zeros = np.zeros(sig.shape[0])
    return {
        "raw": TrialSignals(DT, sig[:, 0], sig[:, 1], sig[:, 2], sig[:, 3], zeros, zeros),
        "vmax": vmax,
        "xs": xs,
        "p2p": float(tail.max() - tail.min()),
        "mpc": mpc,
        "spc": spc,
    }


@pytest.mark.parametrize("delay_ticks", [5, 20, 100, 250])
def test_without_passivity_control_the_delayed_stiff_contact_creates_energy(
    delay_ticks: int,
) -> None:
    run = one_dof(delay_ticks=delay_ticks, mode="off")
    # J out of the channel beyond what went in: 100 times what TDPA lets through (below).
    assert energy_generated_j(run["raw"]) > 0.2
    if delay_ticks >= 20:
        assert not judge([run["raw"]], force_limit_n=1e9).stable


def test_without_passivity_control_the_delayed_stiff_contact_diverges() -> None:
    run = one_dof(delay_ticks=20, mode="off")
    assert run["p2p"] > 0.005  # m: still oscillating against the wall 3 s after contact


@pytest.mark.parametrize("delay_ticks", [5, 20, 100, 250])
def test_with_tdpa_the_channel_creates_no_energy_and_comes_to_rest(delay_ticks: int) -> None:
    run = one_dof(delay_ticks=delay_ticks, mode="tdpa")
    # The physics, from the raw port signals: what the PCs promise, checked without them.
    assert energy_generated_j(run["raw"]) < 0.01  # J
    assert judge([run["raw"]], force_limit_n=1e9).stable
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
