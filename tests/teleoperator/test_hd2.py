"""The HD2-like device: free motion, hardware stops, force limit, speed stop, friction."""

import math

import numpy as np
import pytest

from telerehab.config.master import DeviceConfig
from telerehab.errors import ConfigError
from telerehab.teleoperator.hd2 import HapticDevice

DT = 0.001


def free_device() -> HapticDevice:
    """A frictionless device with the stops and the speed stop far away."""
    cfg = DeviceConfig(workspace_m=(-2.0, 2.0), coulomb_friction_n=0.0, max_speed_m_s=20.0)
    return HapticDevice(cfg, DT)


def test_constant_force_reaches_f_over_b_with_time_constant_m_over_b() -> None:
    dev = free_device()
    m, b, force = dev.cfg.moving_mass_kg, dev.cfg.damping_n_s_m, 0.1
    tau_s = m / b
    n = int(round(6 * tau_s / DT))
    v = np.array([dev.step(force, 0.0).velocity_m_s for _ in range(n)])
    t = (np.arange(n) + 1) * DT
    terminal = force / b
    assert v[-1] == pytest.approx(terminal, rel=5e-3)
    # First-order response v(t) = (F/b)(1 − e^{−t b/m}); implicit Euler adds an O(dt) lag.
    np.testing.assert_allclose(v, terminal * (1 - np.exp(-t / tau_s)), atol=2e-3 * terminal)
    i63 = int(np.argmax(v >= terminal * (1 - math.exp(-1.0))))
    assert t[i63] == pytest.approx(tau_s, abs=2 * DT)


def test_position_integrates_the_new_velocity() -> None:
    dev = free_device()
    x_prev = dev.position_m
    for _ in range(100):
        s = dev.step(0.5, 0.0)
        assert s.position_m - x_prev == pytest.approx(DT * s.velocity_m_s, rel=1e-12)
        x_prev = s.position_m


def test_stops_hold_the_handle_within_a_small_penetration() -> None:
    cfg = DeviceConfig()
    dev = HapticDevice(cfg, DT)
    lo, hi = cfg.workspace_m
    k, m, push = cfg.wall_stiffness_n_m, cfg.moving_mass_kg, 10.0
    for direction, stop in ((1.0, hi), (-1.0, lo)):
        dev.reset()
        xs, speeds = [], []
        for _ in range(3000):
            s = dev.step(direction * push, 0.0)
            xs.append(s.position_m)
            speeds.append(abs(s.velocity_m_s))
        # At rest against the stop: the spring carries the push (up to the dry friction).
        friction = cfg.coulomb_friction_n
        assert s.position_m == pytest.approx(stop + direction * push / k, abs=friction / k)
        assert s.wall_force_n == pytest.approx(-direction * push, abs=cfg.coulomb_friction_n + 1e-9)
        # The impact overshoots no more than the undamped v·√(m/k) at the largest speed reached.
        overshoot = max(direction * (x - stop) for x in xs)
        assert 0.0 < overshoot <= max(speeds) * math.sqrt(m / k)
        assert overshoot < 0.01
    assert dev.wall_ticks > 0


def test_stop_only_pushes_out() -> None:
    dev = HapticDevice(DeviceConfig(coulomb_friction_n=0.0), DT)
    hi = dev.cfg.workspace_m[1]
    dev.reset(position_m=hi)
    for _ in range(500):
        dev.step(20.0, 0.0)
    assert dev.position_m > hi
    forces = []
    while dev.position_m > hi - 0.01:
        forces.append(dev.step(-20.0, 0.0).wall_force_n)
    assert min(forces) < 0.0 and max(forces) <= 0.0  # leaving, it never pulls the handle back in


def test_rendered_force_is_clipped_and_counted() -> None:
    dev = free_device()
    limit = dev.cfg.max_force_n
    s = dev.step(0.0, 3 * limit)
    assert s.rendered_force_n == limit and s.saturated
    s = dev.step(0.0, -3 * limit)
    assert s.rendered_force_n == -limit and s.saturated
    s = dev.step(0.0, 0.5 * limit)
    assert s.rendered_force_n == 0.5 * limit and not s.saturated
    assert dev.saturated_ticks == 2
    dev.reset()
    assert dev.saturated_ticks == 0


def test_speed_stop_switches_the_motors_off() -> None:
    dev = HapticDevice(DeviceConfig(max_speed_m_s=0.2, workspace_m=(-2.0, 2.0)), DT)
    rendered = []
    for _ in range(2000):
        rendered.append(dev.step(5.0, 5.0).rendered_force_n)
    assert dev.overspeed_ticks > 0
    assert 0.0 in rendered and 5.0 in rendered


def test_coulomb_friction_holds_the_handle_below_its_level() -> None:
    dev = HapticDevice(DeviceConfig(coulomb_friction_n=0.5, workspace_m=(-2.0, 2.0)), DT)
    for _ in range(1000):
        s = dev.step(0.4, 0.0)
    assert s.velocity_m_s == 0.0 and s.position_m == 0.0
    for _ in range(2000):
        s = dev.step(0.8, 0.0)
    assert s.velocity_m_s == pytest.approx((0.8 - 0.5) / dev.cfg.damping_n_s_m, rel=0.01)


def test_bad_inputs_are_rejected() -> None:
    dev = HapticDevice(DeviceConfig(), DT)
    with pytest.raises(ValueError, match="hand_force_n = nan"):
        dev.step(float("nan"), 0.0)
    with pytest.raises(ConfigError, match="position_m = 1.0"):
        dev.reset(position_m=1.0)
    with pytest.raises(ConfigError, match="dt_s"):
        HapticDevice(DeviceConfig(), 0.0)
    with pytest.raises(ConfigError, match="wall_stiffness_n_m"):
        HapticDevice(DeviceConfig(), 0.005)
