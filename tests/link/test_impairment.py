import math
from typing import Any

import numpy as np
import pytest

from telerehab.errors import ConfigError
from telerehab.link.impairment import Impairment, ImpairmentConfig

TICK_S = 0.001


def run_lockstep(impairment: Impairment, n_messages: int, n_ticks: int) -> dict[int, int]:
    """Push message k at tick k (k < n_messages); return {k: tick it was popped at}."""
    delivered: dict[int, int] = {}
    for tick in range(n_ticks):
        for payload in impairment.pop_due(tick):
            delivered[int.from_bytes(payload, "big")] = tick
        if tick < n_messages:
            impairment.push(tick.to_bytes(4, "big"), tick)
    return delivered


def run_real_time(impairment: Impairment, n_messages: int, period_s: float) -> list[int]:
    """Push message k at k·period_s; return the indices in delivery order."""
    order: list[int] = []
    for k in range(n_messages):
        now_s = 100.0 + k * period_s
        order.extend(int.from_bytes(p, "big") for p in impairment.pop_due(now_s))
        impairment.push(k.to_bytes(4, "big"), now_s)
    order.extend(int.from_bytes(p, "big") for p in impairment.pop_due(math.inf))
    return order


def test_exact_lockstep_delay_of_d_ticks(rng: np.random.Generator) -> None:
    impairment = Impairment(ImpairmentConfig(delay_s=0.005), rng, tick_period_s=TICK_S)
    assert impairment.lockstep
    impairment.push(b"m", 10)
    assert impairment.next_due() == 15
    assert impairment.pop_due(14) == []
    assert impairment.pop_due(15) == [b"m"]
    assert impairment.in_flight == 0
    delivered = run_lockstep(
        Impairment(ImpairmentConfig(delay_s=0.005), rng, tick_period_s=TICK_S), 50, 100
    )
    assert delivered == {k: k + 5 for k in range(50)}


def test_lockstep_delay_is_at_least_one_tick(rng: np.random.Generator) -> None:
    delivered = run_lockstep(Impairment(ImpairmentConfig(), rng, tick_period_s=TICK_S), 20, 30)
    assert delivered == {k: k + 1 for k in range(20)}
    jittery = ImpairmentConfig(
        delay_s=0.001, jitter_s=0.003, jitter_distribution="normal", preserve_order=False
    )
    delivered = run_lockstep(Impairment(jittery, rng, tick_period_s=TICK_S), 500, 600)
    delays = np.array([delivered[k] - k for k in range(500)])
    assert delays.min() >= 1
    assert np.unique(delays).size > 3  # jitter really varies the delay


def test_real_time_delay(rng: np.random.Generator) -> None:
    impairment = Impairment(ImpairmentConfig(delay_s=0.05), rng)
    assert not impairment.lockstep
    impairment.push(b"m", 10.0)
    due_s = impairment.next_due()
    assert due_s is not None
    np.testing.assert_allclose(due_s, 10.05, rtol=0.0, atol=1e-12)
    assert impairment.pop_due(10.049) == []
    assert impairment.pop_due(due_s) == [b"m"]
    zero_delay = Impairment(ImpairmentConfig(), rng)
    zero_delay.push(b"z", 3.0)
    assert zero_delay.pop_due(3.0) == [b"z"]


def test_uniform_jitter_stays_within_bounds(rng: np.random.Generator) -> None:
    config = ImpairmentConfig(delay_s=0.02, jitter_s=0.005, preserve_order=False)
    impairment = Impairment(config, rng)
    dues = []
    for _ in range(2000):
        impairment.push(b"x", 0.0)
    while (due := impairment.next_due()) is not None:
        dues.append(due)
        impairment.pop_due(due)
    dues_s = np.array(dues)
    assert dues_s.min() >= 0.015 and dues_s.max() <= 0.025
    np.testing.assert_allclose(dues_s.mean(), 0.02, rtol=0.0, atol=4 * 0.005 / np.sqrt(3 * 2000))


def test_same_seed_same_result_and_other_seed_differs() -> None:
    config = ImpairmentConfig(
        delay_s=0.01, jitter_s=0.004, loss="bernoulli", loss_prob=0.2, preserve_order=False
    )

    def run(seed: int) -> dict[int, int]:
        impairment = Impairment(config, np.random.default_rng(seed), tick_period_s=TICK_S)
        return run_lockstep(impairment, 2000, 2100)

    assert run(7) == run(7)
    assert run(7) != run(8)


def test_delays_do_not_depend_on_the_loss_settings() -> None:
    base: dict[str, Any] = dict(delay_s=0.01, jitter_s=0.004, preserve_order=False)
    lossless = run_lockstep(
        Impairment(ImpairmentConfig(**base), np.random.default_rng(3), tick_period_s=TICK_S),
        500,
        600,
    )
    lossy = run_lockstep(
        Impairment(
            ImpairmentConfig(**base, loss="bernoulli", loss_prob=0.3),
            np.random.default_rng(3),
            tick_period_s=TICK_S,
        ),
        500,
        600,
    )
    assert 0 < len(lossy) < len(lossless) == 500
    assert all(lossless[k] == tick for k, tick in lossy.items())


def test_bernoulli_loss_rate(rng: np.random.Generator) -> None:
    p, n = 0.1, 100_000
    impairment = Impairment(ImpairmentConfig(loss="bernoulli", loss_prob=p), rng)
    delivered = 0
    for k in range(n):
        delivered += impairment.push(b"x", float(k))
        impairment.pop_due(float(k))
    rate = 1.0 - delivered / n
    assert impairment.lost == n - delivered
    np.testing.assert_allclose(rate, p, rtol=0.0, atol=4.5 * math.sqrt(p * (1 - p) / n))


def test_gilbert_elliott_stationary_loss_rate_and_bursts(rng: np.random.Generator) -> None:
    config = ImpairmentConfig(
        loss="gilbert_elliott",
        ge_p_good_to_bad=0.02,
        ge_p_bad_to_good=0.2,
        ge_loss_in_bad=0.7,
        ge_loss_in_good=0.01,
    )
    pi_bad = 0.02 / (0.02 + 0.2)
    expected = (1 - pi_bad) * 0.01 + pi_bad * 0.7
    np.testing.assert_allclose(config.stationary_loss_rate(), expected, rtol=1e-12)
    n = 200_000
    impairment = Impairment(config, rng)
    lost = np.zeros(n, dtype=bool)
    for k in range(n):
        lost[k] = not impairment.push(b"x", float(k))
        impairment.pop_due(float(k))
    # Losses are correlated: the variance of the mean is inflated by at most (1+λ)/(1−λ),
    # λ = 1 − p_gb − p_bg the chain's second eigenvalue.
    lam = 1 - 0.02 - 0.2
    sigma = math.sqrt(expected * (1 - expected) / n * (1 + lam) / (1 - lam))
    np.testing.assert_allclose(lost.mean(), expected, rtol=0.0, atol=5 * sigma)
    # Bursty: a loss is much more likely right after a loss than on average.
    p_loss_after_loss = lost[1:][lost[:-1]].mean()
    assert p_loss_after_loss > 3 * expected


def test_loss_model_none_and_extremes(rng: np.random.Generator) -> None:
    assert ImpairmentConfig().stationary_loss_rate() == 0.0
    always = Impairment(ImpairmentConfig(loss="bernoulli", loss_prob=1.0), rng)
    assert not any(always.push(b"x", 0.0) for _ in range(100))
    never = Impairment(ImpairmentConfig(loss="bernoulli", loss_prob=0.0), rng)
    assert all(never.push(b"x", 0.0) for _ in range(100))
    stuck_good = ImpairmentConfig(
        loss="gilbert_elliott", ge_p_good_to_bad=0.0, ge_p_bad_to_good=0.0
    )
    assert stuck_good.stationary_loss_rate() == 0.0


def test_order_is_preserved_when_asked(rng: np.random.Generator) -> None:
    jitter: dict[str, Any] = dict(delay_s=0.05, jitter_s=0.04)
    preserved = run_real_time(Impairment(ImpairmentConfig(**jitter), rng), 1000, 0.001)
    assert preserved == list(range(1000))
    reordered = run_real_time(
        Impairment(ImpairmentConfig(**jitter, preserve_order=False), rng), 1000, 0.001
    )
    assert sorted(reordered) == list(range(1000))
    assert reordered != list(range(1000))


def test_preserved_order_never_delivers_before_own_delay(rng: np.random.Generator) -> None:
    config = ImpairmentConfig(delay_s=0.004, jitter_s=0.003, loss="bernoulli", loss_prob=0.1)
    delivered = run_lockstep(Impairment(config, rng, tick_period_s=TICK_S), 1000, 1100)
    ticks = [delivered[k] for k in sorted(delivered)]
    assert ticks == sorted(ticks)
    assert all(tick - k >= 1 for k, tick in delivered.items())


def test_capacity_overflow_counts_as_lost(rng: np.random.Generator) -> None:
    impairment = Impairment(ImpairmentConfig(delay_s=1.0), rng, capacity=3)
    results = [impairment.push(b"x", 0.0) for _ in range(5)]
    assert results == [True, True, True, False, False]
    assert (impairment.overflowed, impairment.lost, impairment.pushed) == (2, 0, 5)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("delay_s", -0.001),
        ("delay_s", math.inf),
        ("delay_s", 11.0),
        ("delay_s", True),
        ("delay_s", "0.1"),
        ("jitter_s", math.nan),
        ("jitter_distribution", "gauss"),
        ("loss", "random"),
        ("loss_prob", 1.5),
        ("ge_p_good_to_bad", -0.1),
        ("ge_p_bad_to_good", 2.0),
        ("ge_loss_in_bad", math.nan),
        ("ge_loss_in_good", None),
        ("preserve_order", 1),
    ],
)
def test_impairment_config_validation(field: str, value: object) -> None:
    with pytest.raises(ConfigError) as info:
        ImpairmentConfig(**{field: value})  # type: ignore[arg-type]
    message = str(info.value)
    assert message.startswith(f"{field} = {value!r}: must be")


@pytest.mark.parametrize(
    "kwargs", [{"tick_period_s": 0.0}, {"tick_period_s": -1.0}, {"capacity": 0}]
)
def test_impairment_arguments_validation(
    rng: np.random.Generator, kwargs: dict[str, float]
) -> None:
    with pytest.raises(ConfigError):
        Impairment(ImpairmentConfig(), rng, **kwargs)  # type: ignore[arg-type]


def test_impairment_needs_a_generator() -> None:
    with pytest.raises(ConfigError, match="Generator"):
        Impairment(ImpairmentConfig(), 42)  # type: ignore[arg-type]
