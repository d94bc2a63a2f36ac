"""The therapist-side (master) configuration: haptic device, force reflection, operator model."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Final, Literal

from telerehab.config.link import (
    DEFAULT_SLAVE_ENDPOINT,
    ClockConfig,
    LinkConfig,
    NetworkConfig,
    secure_link_from_file,
)
from telerehab.config.loader import from_mapping, load_toml
from telerehab.config.passivity import PassivityConfig
from telerehab.errors import ConfigError
from telerehab.link.receiver import PEER_SILENCE_MAX_S, PEER_SILENCE_MIN_S
from telerehab.validation import bounded, check_fields

OperatorKind = Literal["therapist", "replay"]
ReplayKind = Literal["force", "motion"]
Range = tuple[float, float]


def _check_ranges(obj: object) -> None:
    """Every ``(low, high)`` tuple field of a config dataclass must have low <= high."""
    for f in dataclasses.fields(obj):  # type: ignore[arg-type]
        value = getattr(obj, f.name)
        if isinstance(value, tuple) and len(value) == 2 and not value[0] <= value[1]:
            raise ConfigError(f"{f.name} = {value!r}: must be (low, high) with low <= high")


def device_stability_problem(device: DeviceConfig, dt_s: float) -> str | None:
    """Why the device's walls would be unstable at period ``dt_s`` [s], or None when they are not.

    Semi-implicit Euler on the handle mass m with a wall of stiffness k and damping c is stable
    for ω·dt < 2 (ω = √(k/m)) and c·dt/m < 2 (the handle's own damping is implicit and always
    stable); we require k·dt²/m <= 1 and c·dt/m <= 1.
    """
    m = device.moving_mass_kg
    if device.wall_stiffness_n_m * dt_s**2 / m > 1.0:
        return (
            f"device.wall_stiffness_n_m = {device.wall_stiffness_n_m}: with moving_mass_kg = {m} "
            f"and a {dt_s} s period it must be <= m/dt² = {m / dt_s**2:.6g} (walls go unstable)"
        )
    if device.wall_damping_n_s_m * dt_s / m > 1.0:
        return (
            f"device.wall_damping_n_s_m = {device.wall_damping_n_s_m}: with moving_mass_kg = {m} "
            f"and a {dt_s} s period it must be <= m/dt = {m / dt_s:.6g} (walls go unstable)"
        )
    return None


@dataclass(frozen=True, slots=True)
class DeviceConfig:
    """An HD2-like haptic master along the task axis; the device holds every other axis.

    The Quanser HD2's workspace and force figures are not public (references.md §1); these are
    plausible values for a large counterbalanced 6-DOF parallel device with DC motors, and are
    labelled as choices, not data.

    Attributes:
        moving_mass_kg: apparent handle mass along the axis [kg], in (0, 10].
        damping_n_s_m: viscous damping of the mechanism and motors [N·s/m], in [0, 100].
        coulomb_friction_n: dry friction along the axis [N], in [0, 10]; 0 disables it.
        workspace_m: (lower, upper) hardware stops along the axis [m], 0 = the handle's start,
            each in [-2, 2].
        home_position_m: where the handle starts, in [m] (inside the workspace).
        wall_stiffness_n_m: stiffness of the hardware stop [N/m], in (0, 1e6] and at most
            m/dt² (:func:`device_stability_problem`).
        wall_damping_n_s_m: damping of the stop while penetrated [N·s/m], in [0, 5000] and at
            most m/dt; the stop only pushes out, never pulls the handle in.
        max_force_n: largest continuous force the motors render along the axis [N], in
            (0, 200]; requests beyond it are clipped and counted.
        max_speed_m_s: the device's safety stop in [m/s]: above it the motors render nothing
            (as a driver's velocity fault would), the handle still moves freely.
    """

    moving_mass_kg: float = bounded(0.5, gt=0.0, le=10.0)
    damping_n_s_m: float = bounded(1.5, ge=0.0, le=100.0)
    coulomb_friction_n: float = bounded(0.1, ge=0.0, le=10.0)
    workspace_m: Range = bounded((-0.10, 0.30), ge=-2.0, le=2.0)
    home_position_m: float = bounded(0.0, ge=-2.0, le=2.0)
    wall_stiffness_n_m: float = bounded(1.0e5, gt=0.0, le=1.0e6)
    wall_damping_n_s_m: float = bounded(200.0, ge=0.0, le=5000.0)
    max_force_n: float = bounded(18.0, gt=0.0, le=200.0)
    max_speed_m_s: float = bounded(1.5, gt=0.0, le=20.0)

    def __post_init__(self) -> None:
        check_fields(self)
        lo, hi = self.workspace_m
        if not lo < hi:
            raise ConfigError(f"workspace_m = {self.workspace_m!r}: must be (lower, upper)")
        if not lo <= self.home_position_m <= hi:
            raise ConfigError(
                f"home_position_m = {self.home_position_m}: must lie in workspace_m = "
                f"{self.workspace_m!r}"
            )


@dataclass(frozen=True, slots=True)
class ReflectionConfig:
    """Direct force reflection (seed 003 Fig. 5b) and the master→slave motion scaling.

    Attributes:
        force_scale: rendered force = force_scale × F_e measured at the slave's wrist (1 =
            transparent, the seed's setup; < 1 lowers the therapist's effort, seed 003 VII).
        position_scale: slave displacement = position_scale × master displacement from the
            master's start; velocities scale the same (1 = the seed's setup).
        force_filter_hz: cut-off of the first-order low-pass on the received F_e before it is
            rendered [Hz], in (0, 1000]. See docs/config.md.
    """

    force_scale: float = bounded(1.0, gt=0.0, le=10.0)
    position_scale: float = bounded(1.0, ge=0.1, le=10.0)
    force_filter_hz: float = bounded(30.0, gt=0.0, le=1000.0)

    def __post_init__(self) -> None:
        check_fields(self)


@dataclass(frozen=True, slots=True)
class ReferenceConfig:
    """Ranges of the randomised reference trajectory each participant follows (seed 003 VI-A).

    A reference rests at 0 for a start wait, opens the drawer to ``full_opening_m`` over a motion
    of ``duration_s`` with up to ``max_via_points`` speed changes (some of them pauses) joined by
    minimum-jerk (quintic) segments, then rests at the full opening.

    Attributes:
        full_opening_m: where every reference ends, in [m] (the drawer's travel, 0.25 m).
        start_s: (low, high) wait at rest before the motion starts, in [s].
        duration_s: (low, high) time from the start of the motion to its end, pauses included,
            [s], each in (0, 60].
        max_via_points: largest number of speed changes inside a motion (0 = one smooth opening).
        pause_probability: chance that a via-point is a pause (the reference stops there).
        pause_s: (low, high) length of a pause in [s].
        via_speed_fraction: (low, high) speed through a via-point, as a fraction of the slower
            neighbouring segment's mean speed (≤ 1 keeps the reference monotone).
        max_mean_speed_m_s: no segment may have a mean speed above this, in [m/s]; the
            difficulty cap (a minimum-jerk segment peaks at 1.875 × its mean).
    """

    full_opening_m: float = bounded(0.25, gt=0.0, le=0.25)
    start_s: Range = bounded((0.5, 1.0), ge=0.0, le=30.0)
    duration_s: Range = bounded((5.0, 7.5), gt=0.0, le=60.0)
    max_via_points: int = bounded(2, ge=0, le=5)
    pause_probability: float = bounded(0.3, ge=0.0, le=1.0)
    pause_s: Range = bounded((0.3, 0.8), ge=0.0, le=10.0)
    via_speed_fraction: Range = bounded((0.3, 1.0), ge=0.0, le=1.0)
    max_mean_speed_m_s: float = bounded(0.1, gt=0.0, le=0.5)

    def __post_init__(self) -> None:
        check_fields(self)
        _check_ranges(self)
        motion_s = self.duration_s[0] - self.max_via_points * self.pause_s[1]
        if motion_s <= 0.0 or self.full_opening_m / motion_s > self.max_mean_speed_m_s:
            raise ConfigError(
                f"duration_s = {self.duration_s!r}: the shortest motion "
                f"({self.duration_s[0]} s less {self.max_via_points} pauses of up to "
                f"{self.pause_s[1]} s) must open {self.full_opening_m} m at a mean speed <= "
                f"max_mean_speed_m_s = {self.max_mean_speed_m_s}"
            )


@dataclass(frozen=True, slots=True)
class TherapistPopulationConfig:
    """Ranges from which each simulated participant's parameters are drawn (uniformly).

    Every field but ``reference`` is a (low, high) range of one `TherapistParams` field of the
    same name; see that class for what each means.

    Attributes:
        visual_delay_s: visuomotor delay τ_v [s], each in [0, 1].
        anticipation_s: how far ahead of now the person follows the known reference, in [s].
        arm_stiffness_n_m: arm stiffness K_arm along the axis [N/m], each in (0, 5000].
        arm_damping_ratio: ζ of the arm, B_arm = 2ζ√(K_arm·m_limb).
        limb_mass_kg: effective hand–forearm mass, used only to turn ζ into B_arm, in [kg].
        correction_gain: proportional gain on the delayed visual error [m/m].
        correction_rate_1_s: integral gain on the delayed visual error [1/s].
        correction_limit_m: largest accumulated correction in [m].
        visual_deadband_m: smallest visual error the person acts on, in [m].
        max_force_n: strongest pull or push the person exerts, in [N] (30–50 N).
        noise_force_fraction: signal-dependent noise, std = fraction × |force| (Harris & Wolpert).
        noise_floor_n: noise std at zero force in [N].
        noise_cutoff_hz: corner frequency of the motor noise in [Hz] (muscle force bandwidth).
        trial_variation: coefficient of variation of the per-trial parameter perturbation.
        reference: ranges of the reference trajectory drawn for each participant.
    """

    visual_delay_s: Range = bounded((0.12, 0.22), ge=0.0, le=1.0)
    anticipation_s: Range = bounded((0.05, 0.15), ge=0.0, le=1.0)
    arm_stiffness_n_m: Range = bounded((200.0, 500.0), gt=0.0, le=5000.0)
    arm_damping_ratio: Range = bounded((0.6, 1.0), gt=0.0, le=5.0)
    limb_mass_kg: Range = bounded((1.2, 2.0), gt=0.0, le=20.0)
    correction_gain: Range = bounded((0.3, 0.8), ge=0.0, le=5.0)
    correction_rate_1_s: Range = bounded((0.5, 1.5), ge=0.0, le=20.0)
    correction_limit_m: Range = bounded((0.04, 0.06), ge=0.0, le=1.0)
    visual_deadband_m: Range = bounded((0.001, 0.003), ge=0.0, le=0.05)
    max_force_n: Range = bounded((30.0, 50.0), gt=0.0, le=200.0)
    noise_force_fraction: Range = bounded((0.05, 0.12), ge=0.0, le=1.0)
    noise_floor_n: Range = bounded((0.1, 0.4), ge=0.0, le=10.0)
    noise_cutoff_hz: Range = bounded((5.0, 10.0), gt=0.0, le=100.0)
    trial_variation: Range = bounded((0.03, 0.12), ge=0.0, le=0.5)
    reference: ReferenceConfig = field(default_factory=ReferenceConfig)

    def __post_init__(self) -> None:
        check_fields(self)
        _check_ranges(self)


@dataclass(frozen=True, slots=True)
class ReplayConfig:
    """A recorded operator replayed instead of the simulated therapist.

    Attributes:
        path: the recording (``.npz`` with ``t_s`` and ``force_n`` or ``position_m``); relative
            paths are taken from the config file's folder; required when operator = "replay".
        kind: replay the recorded hand force, or the recorded motion through a stiff hand.
        stiffness_n_m: the hand's spring towards the recorded position (motion replay) [N/m].
        damping_n_s_m: the hand's damping towards the recorded velocity (motion replay) [N·s/m].
        max_force_n: the replayed hand force is clipped to ± this [N].
    """

    path: str = ""
    kind: ReplayKind = "force"
    stiffness_n_m: float = bounded(2000.0, gt=0.0, le=100000.0)
    damping_n_s_m: float = bounded(60.0, ge=0.0, le=10000.0)
    max_force_n: float = bounded(50.0, gt=0.0, le=500.0)

    def __post_init__(self) -> None:
        check_fields(self)


MOVED_MASTER_KEYS: Final = {
    "link.watchdog_timeout_s": "the master's limit on the feedback's age is feedback_timeout_s "
    "(top level); the watchdog is the slave's safety.watchdog_timeout_s",
}
"""Keys of earlier master files → where they went; such a key is refused, naming the new one."""


@dataclass(frozen=True, slots=True)
class MasterConfig:
    """Everything the therapist-side process needs; loaded from TOML by `load_master_config`.

    Attributes:
        seed: seeds the participant draw, their reference and their motor noise.
        timestep_s: master loop period in [s].
        operator: who holds the handle: the simulated therapist or a replayed recording.
        device: the haptic master.
        reflection: force and position scaling between master and slave.
        therapist: the population the simulated participants are drawn from.
        replay: the replayed recording (used when operator = "replay").
        link: session, network (the master connects to the slave) and the impairment of the
            command direction.
        clock: real time or lockstep.
        passivity: time-domain passivity control of the force reflection (the master's PC).
        feedback_timeout_s: feedback older than this is not rendered and the link is shown
            down; also how long a slave's stream must be silent before a restarted slave's
            stream takes over [s], in [0.002, 10]. (The slave's watchdog is its own
            ``safety.watchdog_timeout_s``.)
        push_after_reference_n: once their reference has ended, the simulated therapist pushes
            this much more into the drawer and holds (the delay sweep's stiff-contact
            condition, :class:`~telerehab.teleoperator.operators.contact.KeepPushing`) [N];
            0 = no push.
    """

    seed: int = bounded(0, ge=0)
    timestep_s: float = bounded(0.001, ge=0.0001, le=0.005)
    operator: OperatorKind = "therapist"
    device: DeviceConfig = field(default_factory=DeviceConfig)
    reflection: ReflectionConfig = field(default_factory=ReflectionConfig)
    therapist: TherapistPopulationConfig = field(default_factory=TherapistPopulationConfig)
    replay: ReplayConfig = field(default_factory=ReplayConfig)
    link: LinkConfig = field(
        default_factory=lambda: LinkConfig(
            network=NetworkConfig(connect=(DEFAULT_SLAVE_ENDPOINT,))
        )
    )
    clock: ClockConfig = field(default_factory=ClockConfig)
    passivity: PassivityConfig = field(default_factory=PassivityConfig)
    push_after_reference_n: float = bounded(0.0, ge=0.0, le=50.0)
    feedback_timeout_s: float = bounded(0.05, ge=PEER_SILENCE_MIN_S, le=PEER_SILENCE_MAX_S)

    def __post_init__(self) -> None:
        check_fields(self)
        problem = device_stability_problem(self.device, self.timestep_s)
        if problem is not None:
            raise ConfigError(problem)
        reach_m = (self.device.workspace_m[1] - self.device.home_position_m)
        reach_m *= self.reflection.position_scale
        opening = self.therapist.reference.full_opening_m
        if reach_m < opening:
            raise ConfigError(
                f"device.workspace_m = {self.device.workspace_m!r}: from home_position_m = "
                f"{self.device.home_position_m} at reflection.position_scale = "
                f"{self.reflection.position_scale} the handle reaches {reach_m:.6g} m of the "
                f"task, less than therapist.reference.full_opening_m = {opening}"
            )
        if self.operator == "replay" and not self.replay.path:
            raise ConfigError("replay.path = '': operator = 'replay' needs a recording file")
        if self.clock.wall_clock_steps_s:
            raise ConfigError(
                f"clock.wall_clock_steps_s = {self.clock.wall_clock_steps_s!r}: the master "
                "does not honour wall-clock jumps (a slave-only test hook); allowed: []"
            )


def master_config_from_mapping(
    data: dict[str, object], source: str, base_dir: Path | None = None
) -> MasterConfig:
    """Validate a parsed mapping into a MasterConfig; resolve and check the replay file.

    With ``link.security`` on, its paths are resolved too and the therapist's certificate is
    checked (:func:`~telerehab.config.link.secure_link_from_file`).

    Args:
        data: the parsed TOML.
        source: where it came from (a file name), used in error messages.
        base_dir: folder that a relative ``replay.path`` and the ``link.security`` files are
            taken from (default: the cwd).

    Raises:
        ConfigError: naming the source, field, value and allowed range (a
            ``CertificateError`` for the secure link's files).
    """
    cfg = from_mapping(MasterConfig, data, source, MOVED_MASTER_KEYS)
    link = secure_link_from_file(cfg.link, "master", source, base_dir)
    if link is not cfg.link:
        cfg = dataclasses.replace(cfg, link=link)
    if cfg.operator != "replay":
        return cfg
    path = Path(cfg.replay.path)
    if not path.is_absolute() and base_dir is not None:
        path = base_dir / path
    if not path.is_file():
        raise ConfigError(
            f"{source}: replay.path = {cfg.replay.path!r}: recording not found ({path})"
        )
    return dataclasses.replace(cfg, replay=dataclasses.replace(cfg.replay, path=str(path)))


def load_master_config(path: str | Path) -> MasterConfig:
    """Load and validate a master TOML file.

    Raises:
        ConfigError: one line naming the file, the field, the value and what is allowed.
    """
    return master_config_from_mapping(load_toml(path), str(path), Path(path).parent)
