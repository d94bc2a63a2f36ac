"""The raw-signal stability judgement: it flags what is unstable and passes what is not."""

import numpy as np
import pytest

from telerehab.experiments.stability import (
    ENERGY_GENERATED_J,
    OSCILLATION_N,
    TrialSignals,
    channel_energy_j,
    energy_generated_j,
    judge,
    oscillation,
)

DT = 1e-3
LIMIT_N = 60.0
GUARD_N = 48.0


def _opening(seconds: float = 8.0) -> tuple[np.ndarray, np.ndarray]:
    """A drawer opened 0.25 m in ``seconds`` (minimum jerk), then held: time, velocity."""
    t = np.arange(0.0, seconds + 2.0, DT)
    tau = np.clip(t / seconds, 0.0, 1.0)
    v = 0.25 / seconds * (30 * tau**2 - 60 * tau**3 + 30 * tau**4)
    return t, v


def _transparent(v: np.ndarray, f: np.ndarray, **kw: np.ndarray) -> TrialSignals:
    """An ideal channel at no delay: the slave moves as the handle, the handle feels F_e."""
    zeros = np.zeros_like(v)
    base = {
        "slave_force_n": f,
        "slave_velocity_m_s": v,
        "master_force_n": f,
        "master_velocity_m_s": v,
        "force_limit": zeros,
        "speed_limit": zeros,
    }
    base.update(kw)
    return TrialSignals(dt_s=DT, **base)


def _drawer_force(v: np.ndarray) -> np.ndarray:
    """Friction of a drawer (Coulomb, smoothed, and viscous) on the grip [N]."""
    return -8.0 * np.tanh(v / 0.005) - 20.0 * v


def test_a_known_stable_case_passes() -> None:
    # Opening a drawer through a transparent channel, then an impact that rings and decays.
    t, v = _opening()
    f = _drawer_force(v)
    hit = t >= 8.5
    f = f + np.where(hit, 25.0 * np.exp(-(t - 8.5) / 0.03) * np.sin(2 * np.pi * 40 * (t - 8.5)), 0)
    verdict = judge([_transparent(v, f)], LIMIT_N)
    assert verdict.stable, verdict
    assert verdict.channel_energy_generated_j < 1e-9  # lossless: in = out at every tick
    assert verdict.oscillation_n < OSCILLATION_N  # the ringing fades within the window


def test_an_injected_energy_leak_is_found_by_the_audit() -> None:
    t, v = _opening()
    f = _drawer_force(v)
    # A leak at the master: the motors push the handle along its motion, b·v_h (b = 10 N·s/m).
    b = 10.0
    leaky = _transparent(v, f, master_force_n=f + b * v)
    expected_j = float(np.sum(DT * b * v * v))
    assert energy_generated_j(leaky) == pytest.approx(expected_j, rel=1e-6)
    # The same leak at the slave: it moves 30 % faster than the handle asks, into the drawer.
    fast = 1.3 * v
    slave_leak = _transparent(v, _drawer_force(fast), slave_velocity_m_s=fast)
    w = channel_energy_j(slave_leak)
    assert w[-1] > 0.0 and w.max() == pytest.approx(energy_generated_j(slave_leak))
    # Scaled up until it crosses the threshold, the verdict says "energy" and nothing else.
    big = _transparent(v, f, master_force_n=f + 10 * b * v)
    verdict = judge([big], LIMIT_N)
    assert verdict.channel_energy_generated_j > ENERGY_GENERATED_J
    assert verdict.reasons == ("energy",)


def _guard_capped_limit_cycle() -> TrialSignals:
    """The slave against a wall, oscillating at 8 Hz with a growing amplitude that the force
    guard caps at 48 N; the therapist holds the handle still (no energy in)."""
    t = np.arange(0.0, 10.0, DT)
    k_n_m, b_n_s_m = 10_000.0, 30.0
    amp_m = np.minimum(1e-4 * np.exp(t / 1.5), 2.4e-3)  # capped: the guard stops the growth
    x = 2.5e-3 + amp_m * np.sin(2 * np.pi * 8.0 * t)  # depth into the wall, always in contact
    v = np.gradient(x, DT)
    f = -(k_n_m * x + b_n_s_m * v)  # the wall's force on the grip, peaks of about 52 N
    zeros = np.zeros_like(t)
    return TrialSignals(
        dt_s=DT,
        slave_force_n=f,
        slave_velocity_m_s=v,
        master_force_n=np.roll(f, 100),  # rendered one round trip late
        master_velocity_m_s=zeros,
        force_limit=(np.abs(f) >= GUARD_N).astype(float),
        speed_limit=zeros,
    )


def test_a_limit_cycle_whose_amplitude_the_guard_caps_is_flagged() -> None:
    trial = _guard_capped_limit_cycle()
    assert np.abs(trial.slave_force_n).max() < LIMIT_N  # under the limit: the old rule passed it
    verdict = judge([trial], LIMIT_N)
    assert not verdict.stable
    assert "guard" in verdict.reasons and verdict.guard_active_ticks > 0
    # The physics alone says so too: a guard that did not report itself changes nothing else.
    silent = TrialSignals(
        dt_s=DT,
        slave_force_n=trial.slave_force_n,
        slave_velocity_m_s=trial.slave_velocity_m_s,
        master_force_n=trial.master_force_n,
        master_velocity_m_s=trial.master_velocity_m_s,
        force_limit=np.zeros_like(trial.force_limit),
        speed_limit=trial.speed_limit,
    )
    quiet = judge([silent], LIMIT_N)
    assert {"energy", "oscillation"} <= set(quiet.reasons)
    assert quiet.oscillation_hz == pytest.approx(8.0, abs=0.5)


def test_a_line_is_found_at_its_amplitude_and_a_step_or_slow_motion_is_not_one() -> None:
    t = np.arange(0.0, 10.0, DT)
    for hz in (1.0, 3.0, 40.0):
        amp, found_hz = oscillation(10.0 * np.sin(2 * np.pi * hz * t), DT)
        assert amp == pytest.approx(10.0, rel=0.15) and found_hz == pytest.approx(hz, abs=0.3)
    assert oscillation(10.0 * np.sin(2 * np.pi * 0.3 * t), DT)[0] < 1.0  # the therapist's pace
    assert oscillation(np.where(t > 5.0, -45.0, -8.0), DT)[0] < 1.0  # the drawer hits the stop
    rng = np.random.default_rng(0)
    assert oscillation(rng.normal(0.0, 2.0, t.size), DT)[0] < 1.0  # sensor-like noise


def test_the_verdict_spans_every_trial_and_counts_each_guard_tick() -> None:
    t, v = _opening()
    f = _drawer_force(v)
    flags = np.zeros_like(v)
    flags[100:103] = 1.0
    clean = _transparent(v, f)
    speed = _transparent(v, f, speed_limit=flags)
    both = _transparent(v, f, speed_limit=flags, force_limit=flags)
    verdict = judge([clean, speed, both], LIMIT_N)
    assert verdict.reasons == ("guard",)
    assert (verdict.guard_active_ticks, verdict.speed_limit_ticks) == (6, 6)
    assert verdict.force_limit_ticks == 3
