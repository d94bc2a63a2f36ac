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
from telerehab.validation import bounded, check_fields


@dataclass(frozen=True, slots=True)
class SweepConfig:
    """What the delay sweep runs.

    Attributes:
        delays_ms: one-way delays, each direction [ms].
        jitter_pct: jitter as a percentage of the delay (uniform, order kept).
        loss_pct: Bernoulli loss [%] per direction.
        passivity: the settings compared (``off_damped``: the ablation of TDPA's damper).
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

    delays_ms: tuple[float, ...] = bounded(
        (0.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0, 400.0), ge=0.0, le=2000.0
    )
    jitter_pct: float = bounded(10.0, ge=0.0, le=100.0)
    loss_pct: float = bounded(2.0, ge=0.0, lt=100.0)
    passivity: tuple[PassivityMode, ...] = ("off", "off_damped", "tdpa")
    trials: int = bounded(3, ge=1, le=100)
    participant: int = bounded(1, ge=0)
    seed: int = 0
    trial_duration_s: float = bounded(10.0, ge=1.0, le=600.0)
    imitation_duration_s: float = bounded(12.0, ge=2.0, le=600.0)
    push_n: float = bounded(5.0, ge=0.0, le=50.0)
    clock: ClockMode = "lockstep"

    def __post_init__(self) -> None:
        check_fields(self)
        for name in ("delays_ms", "passivity"):
            if not getattr(self, name):
                raise ConfigError(f"{name} = (): must name at least one")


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
