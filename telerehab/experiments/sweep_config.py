"""What the delay sweep runs (SweepConfig) and each point's link settings (link_configs)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from telerehab.config.link import with_overrides
from telerehab.config.master import MasterConfig
from telerehab.config.slave import SlaveConfig
from telerehab.errors import ConfigError
from telerehab.passivity import PassivityMode
from telerehab.timing.clock import ClockMode


@dataclass(frozen=True, slots=True)
class SweepConfig:
    """What the delay sweep runs.

    Attributes:
        delays_ms: one-way delays, each direction [ms].
        jitter_pct: jitter as a percentage of the delay (uniform, order kept).
        loss_pct: Bernoulli loss [%] per direction.
        passivity: the settings compared.
        trials: TMKT demonstrations per delay and setting.
        participant: who demonstrates.
        seed: the sweep's seed.
        trial_duration_s: length of a demonstration [s] (the delay is added on top, so the
            therapist has the same time after seeing the task).
        imitation_duration_s: length of an imitation run [s].
        push_n: the extra push into the obstacle in the stiff-contact condition [N].
        clock: ``lockstep`` (one process, simulated time, deterministic) or ``realtime`` (each
            trial as two real processes over Zenoh on loopback, 1 kHz wall clock).
    """

    delays_ms: tuple[float, ...] = (0.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0, 400.0)
    jitter_pct: float = 10.0
    loss_pct: float = 2.0
    passivity: tuple[PassivityMode, ...] = ("off", "tdpa")
    trials: int = 3
    participant: int = 1
    seed: int = 0
    trial_duration_s: float = 10.0
    imitation_duration_s: float = 12.0
    push_n: float = 5.0
    clock: ClockMode = "lockstep"

    def __post_init__(self) -> None:
        if not self.delays_ms or any(not (0.0 <= d <= 2000.0) for d in self.delays_ms):
            raise ConfigError(f"delays_ms = {self.delays_ms}: need values in 0 … 2000 ms")
        if not 0.0 <= self.jitter_pct <= 100.0:
            raise ConfigError(f"jitter_pct = {self.jitter_pct}: need 0 … 100")
        if not 0.0 <= self.loss_pct < 100.0:
            raise ConfigError(f"loss_pct = {self.loss_pct}: need 0 … < 100")
        bad = [p for p in self.passivity if p not in ("off", "tdpa")]
        if bad or not self.passivity:
            raise ConfigError(f"passivity = {self.passivity}: available off, tdpa")
        if not 1 <= self.trials <= 100:
            raise ConfigError(f"trials = {self.trials}: need 1 … 100")
        if self.clock not in ("lockstep", "realtime"):
            raise ConfigError(f"clock = {self.clock!r}: available lockstep, realtime")


def link_configs(
    master: MasterConfig,
    slave: SlaveConfig,
    delay_ms: float,
    cfg: SweepConfig,
    passivity: PassivityMode,
) -> tuple[MasterConfig, SlaveConfig]:
    """Both sides with the sweep point's impairment in both directions and its passivity."""
    jitter = delay_ms * cfg.jitter_pct / 100.0
    loss = cfg.loss_pct / 100.0
    out = []
    for side in (master, slave):
        link = with_overrides(side.link, delay_ms=delay_ms, jitter_ms=jitter, loss=loss)
        out.append(
            dataclasses.replace(
                side,
                link=link,
                seed=cfg.seed,
                passivity=dataclasses.replace(side.passivity, mode=passivity),
            )
        )
    m, s = out
    assert isinstance(m, MasterConfig) and isinstance(s, SlaveConfig)
    return m, s
