"""What the faults experiment runs: the fault names, its settings, how scheduled faults inject.

Pure configuration, no processes: the other modules of the package run (``injections``),
judge (``verdict``) and report (``report``) what is planned here. See ``docs/faults.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Final, Literal, get_args

from telerehab.errors import ConfigError, TelerehabError
from telerehab.validation import bounded, check_fields

FaultName = Literal[
    "master_crash",
    "slave_crash",
    "link_flapping",
    "burst_loss",
    "delay_steps",
    "router_restart",
    "clock_jump",
]
FAULTS: Final[tuple[FaultName, ...]] = get_args(FaultName)
ScheduledFault = Literal["link_flapping", "burst_loss", "delay_steps", "clock_jump"]
"""The faults written into the sides' configs (no event needed to fire them)."""
SETTLE_S: Final = 1.0
"""A fault's window ends this long after the session recovered from it [s]."""
FULL_OPENING_M: Final = 0.24
"""A demonstration has finished when the drawer is open this far [m] (travel 0.25 m)."""


@dataclass(frozen=True, slots=True)
class FaultsConfig:
    """What ``telerehab experiment faults`` runs.

    Attributes:
        seed: the session seed (participant, motor noise, burst-loss draws).
        faults: which faults, in order.
        participant: the simulated participant demonstrating.
        trial_s: each master's run [s] (the references end by 8.5 s).
        hold_margin_ticks: ticks a hold may come after the watchdog timeout and still pass.
        trigger_drawer_m: event-driven faults (crashes, router) fire when the drawer passes
            this opening in the slave's feedback [m].
        flap_start_s: session time of the first link cut [s].
        flap_down_s: each cut's length [s].
        flap_up_s: the link up between cuts [s].
        flap_cycles: cuts.
        delay_steps_s: ``(at_s, delay_s)`` one-way delay steps in session time, both ways.
        burst_p_good_to_bad: Gilbert–Elliott good → bad per message, both ways.
        burst_p_bad_to_good: bad → good per message (mean burst 1/p messages).
        clock_jumps_s: ``(at_s, jump_s)`` jumps of the slave's wall clock in session time.
        router_down_s: how long the router stays down before it is restarted [s].
        start_timeout_s: longest wait for a process or an event [s].
    """

    seed: int = bounded(0, ge=0)
    faults: tuple[FaultName, ...] = FAULTS
    participant: int = bounded(1, ge=0)
    trial_s: float = bounded(12.0, ge=8.0, le=60.0)
    hold_margin_ticks: int = bounded(2, ge=0)
    trigger_drawer_m: float = bounded(0.08, gt=0.0, lt=FULL_OPENING_M)
    flap_start_s: float = bounded(3.0, ge=0.0)
    flap_down_s: float = bounded(0.2, gt=0.0)
    flap_up_s: float = bounded(0.3, gt=0.0)
    flap_cycles: int = bounded(5, ge=1)
    delay_steps_s: tuple[tuple[float, float], ...] = (
        (2.0, 0.03),
        (3.0, 0.1),
        (4.0, 0.3),
        (5.5, 0.0),
    )
    burst_p_good_to_bad: float = bounded(0.001, gt=0.0, le=1.0)
    burst_p_bad_to_good: float = bounded(0.01, gt=0.0, le=1.0)
    clock_jumps_s: tuple[tuple[float, float], ...] = ((3.0, 5.0), (6.0, -5.0))
    router_down_s: float = bounded(0.5, gt=0.0, le=60.0)
    start_timeout_s: float = bounded(60.0, gt=0.0, le=3600.0)

    def __post_init__(self) -> None:
        """Validate the fault names and the numbers.

        Raises:
            ConfigError: naming the field, the value and what is allowed.
        """
        check_fields(self)
        bad = [f for f in self.faults if f not in FAULTS]
        if bad or not self.faults or len(set(self.faults)) != len(self.faults):
            raise ConfigError(
                f"faults = {','.join(self.faults)!r}: unknown or repeated; available: "
                f"{', '.join(FAULTS)}"
            )

    def outages_s(self) -> tuple[tuple[float, float], ...]:
        """The link-flapping cuts as ``(start_s, end_s)`` windows of session time."""
        period_s = self.flap_down_s + self.flap_up_s
        return tuple(
            (
                round(self.flap_start_s + k * period_s, 6),
                round(self.flap_start_s + k * period_s + self.flap_down_s, 6),
            )
            for k in range(self.flap_cycles)
        )


class FaultRunError(TelerehabError, RuntimeError):
    """A fault's session could not be run (a process did not start, an event never came)."""


def parse_faults(text: str | None) -> tuple[FaultName, ...]:
    """``--only`` as fault names (None or empty: every fault).

    Raises:
        ConfigError: a name is unknown (the message lists the available ones).
    """
    if not text:
        return FAULTS
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    bad = [n for n in names if n not in FAULTS]
    if bad:
        raise ConfigError(f"--only {text!r}: unknown fault {bad[0]!r}; available: "
                          f"{', '.join(FAULTS)}")
    return tuple(f for f in FAULTS if f in names)


@dataclass(frozen=True)
class Injection:
    """A fault written into the sides' configs (no event needed to fire it).

    Attributes:
        impairment: ``[link.impairment]`` keys of both sides (each its outgoing direction).
        slave_clock: ``[clock]`` keys of the slave.
        injected: what it does, one sentence.
        t_from_s: session time from which the fault's window runs [s].
        t_to_s: session time at which the fault is over [s] (inf: the whole run).
    """

    impairment: dict[str, Any]
    slave_clock: dict[str, Any]
    injected: str
    t_from_s: float
    t_to_s: float


def injection(fault: ScheduledFault, cfg: FaultsConfig) -> Injection:
    """How a scheduled fault is injected (the config keys each side gets)."""
    if fault == "link_flapping":
        windows = cfg.outages_s()
        return Injection(
            {"outages_s": [list(w) for w in windows]},
            {},
            f"both directions cut {cfg.flap_cycles}× for {1e3 * cfg.flap_down_s:.0f} ms, "
            f"{1e3 * cfg.flap_up_s:.0f} ms up between, from {cfg.flap_start_s} s of session "
            "time (link.impairment.outages_s)",
            windows[0][0] - 0.05,
            windows[-1][1],
        )
    if fault == "burst_loss":
        return Injection(
            {
                "loss": "gilbert_elliott",
                "ge_p_good_to_bad": cfg.burst_p_good_to_bad,
                "ge_p_bad_to_good": cfg.burst_p_bad_to_good,
                "ge_loss_in_bad": 1.0,
                "ge_loss_in_good": 0.0,
            },
            {},
            f"Gilbert–Elliott loss both ways all run: p(good→bad) {cfg.burst_p_good_to_bad}, "
            f"p(bad→good) {cfg.burst_p_bad_to_good} (mean burst "
            f"{1 / cfg.burst_p_bad_to_good:.0f} messages), all lost in a burst",
            0.0,
            math.inf,  # to the last command (the master's end is no burst)
        )
    if fault == "delay_steps":
        steps = " → ".join(f"{1e3 * d:.0f} ms at {t:g} s" for t, d in cfg.delay_steps_s)
        return Injection(
            {"delay_steps_s": [list(s) for s in cfg.delay_steps_s]},
            {},
            f"one-way delay both ways 0 → {steps} (link.impairment.delay_steps_s)",
            cfg.delay_steps_s[0][0] - 0.05,
            cfg.delay_steps_s[-1][0] + 0.5,
        )
    jumps = ", ".join(f"{j:+g} s at {t:g} s" for t, j in cfg.clock_jumps_s)
    return Injection(
        {},
        {"wall_clock_steps_s": [list(s) for s in cfg.clock_jumps_s]},
        f"the slave's wall clock jumps {jumps} (clock.wall_clock_steps_s)",
        cfg.clock_jumps_s[0][0] - 0.05,
        cfg.clock_jumps_s[-1][0] + 0.5,
    )
