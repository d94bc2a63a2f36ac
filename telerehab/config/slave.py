"""The patient-side (slave) configuration: scene, drawer, patient, model, controller, safety."""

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

ControlMode = Literal["rmkt_impedance", "rmkt_admittance", "tmkt"]
TmktForceInput = Literal["full", "none"]
SceneName = Literal["rehab_drawer", "sia5f"]


@dataclass(frozen=True, slots=True)
class SimConfig:
    """MuJoCo simulation settings.

    Attributes:
        scene: which scene of ``scenes/``: the rehabilitation cell or the robot alone.
        timestep_s: physics and control period in [s] (one controller tick per physics step).
        drawer_attached: whether the end-effector is welded to the drawer handle.
    """

    scene: SceneName = "rehab_drawer"
    timestep_s: float = bounded(0.001, ge=0.0001, le=0.005, doc="control period [s]")
    drawer_attached: bool = True

    def __post_init__(self) -> None:
        check_fields(self)


@dataclass(frozen=True, slots=True)
class DrawerConfig:
    """The drawer: friction from the objects inside (seed 003), optional closing spring (seed 002).

    Attributes:
        coulomb_friction_n: dry friction of the slide in [N].
        viscous_damping_n_s_m: viscous friction of the slide in [N·s/m].
        closing_spring_n_m: stiffness of a spring pulling the drawer shut in [N/m] (0 = none).
        blocked_at_m: an obstacle in the drawer stops it at this opening in [m] (0 = none: the
            drawer's own end stop at its full travel); the stiff contact of the delay sweep.
    """

    coulomb_friction_n: float = bounded(3.0, ge=0.0, le=200.0)
    viscous_damping_n_s_m: float = bounded(5.0, ge=0.0, le=1000.0)
    closing_spring_n_m: float = bounded(0.0, ge=0.0, le=2000.0)
    blocked_at_m: float = bounded(0.0, ge=0.0, le=0.25)

    def __post_init__(self) -> None:
        check_fields(self)


@dataclass(frozen=True, slots=True)
class PatientConfig:
    """The simulated patient: a weak spring on the drawer front, plus optional active effort.

    Its rest point lies short of fully open so the patient alone cannot finish the task.

    Attributes:
        enabled: whether the patient acts at all.
        stiffness_n_m: spring stiffness in [N/m].
        rest_position_m: drawer opening at which the spring is relaxed in [m].
        active_effort_n: constant extra pull in the opening direction in [N].
    """

    enabled: bool = True
    stiffness_n_m: float = bounded(40.0, ge=0.0, le=1000.0)
    rest_position_m: float = bounded(0.15, ge=0.0, le=0.25)
    active_effort_n: float = bounded(0.0, ge=-50.0, le=50.0)

    def __post_init__(self) -> None:
        check_fields(self)


@dataclass(frozen=True, slots=True)
class ModelErrorConfig:
    """How the controller's Pinocchio model deliberately differs from the simulated robot.

    Attributes:
        mass_scale: factor on every link mass in the model (1 = exact).
        inertia_scale: factor on every link rotational inertia in the model (1 = exact).
        include_armature: whether the model knows the reflected rotor inertias.
    """

    mass_scale: float = bounded(1.0, gt=0.0, le=5.0)
    inertia_scale: float = bounded(1.0, gt=0.0, le=5.0)
    include_armature: bool = True

    def __post_init__(self) -> None:
        check_fields(self)


@dataclass(frozen=True, slots=True)
class ImpedanceConfig:
    """Target impedance along the task (drawer) axis and stiffness of every other direction.

    Attributes:
        mass_kg: target mass M_d in [kg].
        damping_n_s_m: target damping B_d in [N·s/m].
        stiffness_n_m: target stiffness K_d in [N/m].
        off_axis_frequency_hz: natural frequency of the stiff hold of the other translations [Hz].
        rotation_frequency_hz: natural frequency of the stiff orientation hold in [Hz].
        hold_damping_ratio: damping ratio of both stiff holds.
    """

    mass_kg: float = bounded(5.0, gt=0.0, le=100.0)
    damping_n_s_m: float = bounded(80.0, ge=0.0, le=20000.0)
    stiffness_n_m: float = bounded(0.0, ge=0.0, le=20000.0)
    off_axis_frequency_hz: float = bounded(8.0, gt=0.0, le=40.0)
    rotation_frequency_hz: float = bounded(8.0, gt=0.0, le=40.0)
    hold_damping_ratio: float = bounded(1.0, gt=0.0, le=5.0)

    def __post_init__(self) -> None:
        check_fields(self)


@dataclass(frozen=True, slots=True)
class AdmittanceConfig:
    """Seed 002's admittance law f = Λẍ + Ψẋ + Γx (section II-A); defaults are the paper's values.

    Attributes:
        inertia_kg: Λ in [kg] (paper: 0).
        damping_n_s_m: Ψ in [N·s/m] (paper: 5 N·s/mm).
        stiffness_n_m: Γ in [N/m] (paper: 0.1 N/mm).
    """

    inertia_kg: float = bounded(0.0, ge=0.0, le=100.0)
    damping_n_s_m: float = bounded(5000.0, gt=0.0, le=100000.0)
    stiffness_n_m: float = bounded(100.0, ge=0.0, le=100000.0)

    def __post_init__(self) -> None:
        check_fields(self)


@dataclass(frozen=True, slots=True)
class TDEConfig:
    """Time-delay estimation (references.md §2).

    Attributes:
        enabled: TDE on; off = computed torque with the (imperfect) Pinocchio model.
        mbar_fraction: M̄_ii as this fraction of the workspace minimum of M_ii(q), used when
            ``mbar_kg_m2`` is empty.
        mbar_kg_m2: explicit constant diagonal M̄ in [kg·m²], 7 values, or empty.
        filter_alpha: first-order low-pass weight on q̈(t−L) and τ(t−L) (1 = no filter).
    """

    enabled: bool = True
    mbar_fraction: float = bounded(0.8, gt=0.0, lt=2.0)
    mbar_kg_m2: tuple[float, ...] = ()
    filter_alpha: float = bounded(0.6, gt=0.0, le=1.0)

    def __post_init__(self) -> None:
        check_fields(self)
        if self.mbar_kg_m2 and len(self.mbar_kg_m2) != 7:
            raise ConfigError(f"mbar_kg_m2 = {self.mbar_kg_m2!r}: must have 7 values or none")
        if any(not v > 0 for v in self.mbar_kg_m2):
            raise ConfigError(f"mbar_kg_m2 = {self.mbar_kg_m2!r}: every value must be > 0")


@dataclass(frozen=True, slots=True)
class ControllerConfig:
    """The slave's controller.

    Attributes:
        mode: RMKT with the TDE impedance (F_e input), RMKT with seed 002's admittance, or TMKT
            (desired-velocity input).
        impedance: target impedance in RMKT (compliant: the therapist moves the robot by hand).
        tmkt_impedance: target impedance in TMKT (stiffer: the slave tracks the master's motion
            and still yields to the patient and to end stops with this stiffness).
        admittance: seed 002 admittance parameters (used in ``rmkt_admittance``).
        tde: time-delay estimation.
        nullspace_frequency_hz: natural frequency of the null-space posture pull to home [Hz].
        tmkt_drift_gain_1_s: in TMKT the reference speed is the master's speed plus this gain
            times the position drift between the master's (re-anchored) position and the
            reference, so losses and limits do not leave a lasting offset [1/s]; 0 = off.
        tmkt_resume_speed_m_s: in TMKT, when the same master stream comes back after a hold,
            the largest speed at which the drift term brings the slave back to the master's
            position mapping [m/s], in [0, 0.3]; 0 = re-anchor instead. A new stream is always
            re-anchored. See docs/config.md.
        tmkt_command_filter_hz: cut-off of the first-order low-pass on the master's velocity
            command in TMKT [Hz], in (0, 500]; the reference acceleration is the derivative of
            the filtered command. See docs/config.md.
        tmkt_master_filter_hz: cut-off of the first-order low-pass on the master's velocity as
            it arrives over the link, before the drift term [Hz], in [0, 500]; 0 = off. The
            light master handle carries the therapist's motor noise and the force-reflection
            loop's ~55 Hz mode, which the slave reproduced as ripple (docs/tmkt_ripple.md).
        tmkt_force_input: whether the TMKT impedance is fed the measured F_e besides ẋ_d:
            ``full`` (default: the slave yields to the drawer, the patient and a contact with
            K_d) or ``none`` (seed 003: ẋ_d instead of F_e; stiff tracking, measured to ripple
            more and to push harder on a contact). See docs/tmkt_ripple.md.
    """

    mode: ControlMode = "tmkt"
    impedance: ImpedanceConfig = field(default_factory=ImpedanceConfig)
    tmkt_impedance: ImpedanceConfig = field(
        default_factory=lambda: ImpedanceConfig(
            mass_kg=5.0, damping_n_s_m=245.0, stiffness_n_m=3000.0
        )
    )
    admittance: AdmittanceConfig = field(default_factory=AdmittanceConfig)
    tde: TDEConfig = field(default_factory=TDEConfig)
    nullspace_frequency_hz: float = bounded(1.0, gt=0.0, le=20.0)
    tmkt_drift_gain_1_s: float = bounded(2.0, ge=0.0, le=50.0)
    tmkt_command_filter_hz: float = bounded(50.0, gt=0.0, le=500.0)
    tmkt_resume_speed_m_s: float = bounded(0.03, ge=0.0, le=0.3)
    tmkt_master_filter_hz: float = bounded(
        3.0, ge=0.0, le=500.0, doc="TMKT: low-pass on the master's velocity, 0 = off [Hz]"
    )
    tmkt_force_input: TmktForceInput = "full"

    def __post_init__(self) -> None:
        check_fields(self)


@dataclass(frozen=True, slots=True)
class SafetyConfig:
    """Limits the slave enforces whatever it is asked (style.md §7).

    Attributes:
        max_force_n: largest interaction force the slave will push with, along the task axis [N].
        max_speed_m_s: largest end-effector reference speed [m/s].
        tmkt_max_speed_m_s: the reference speed limit in TMKT, applied with ``max_speed_m_s``
            (the lower of the two counts) [m/s], in (0, 2]. Why it is lower: docs/config.md.
        max_accel_m_s2: largest reference acceleration fed forward [m/s²].
        axis_range_m: soft limits of the reference along the task axis [m] (0 = home, the
            closed drawer); set just beyond the drawer's travel so the end stops are met slowly.
        approach_accel_m_s2: braking deceleration towards a soft limit [m/s²]: the reference
            speed towards it is capped at √(2·a·d) + contact speed, d the distance left.
        contact_speed_m_s: the speed allowed at the soft limit itself [m/s].
        workspace_min_m: lower corner of the allowed end-effector box in the world [m].
        workspace_max_m: upper corner of the allowed end-effector box in the world [m].
        joint_velocity_scale: fraction of each joint's rated speed that is allowed.
        joint_margin_rad: distance from a joint limit at which the slave starts pushing back [rad].
        torque_scale: fraction of each actuator's torque range that may be used.
        watchdog_timeout_s: no valid command from the master for this long holds the slave
            (safe hold); also how long a master's stream must be silent before a restarted
            master's stream takes over [s], in [0.002, 10].
    """

    max_force_n: float = bounded(60.0, gt=0.0, le=500.0)
    max_speed_m_s: float = bounded(0.3, gt=0.0, le=2.0)
    tmkt_max_speed_m_s: float = bounded(0.12, gt=0.0, le=2.0)
    max_accel_m_s2: float = bounded(3.0, gt=0.0, le=50.0)
    axis_range_m: tuple[float, float] = (-0.002, 0.252)
    approach_accel_m_s2: float = bounded(0.5, gt=0.0, le=20.0)
    contact_speed_m_s: float = bounded(0.02, ge=0.0, le=0.5)
    workspace_min_m: tuple[float, float, float] = (0.35, -0.25, 0.25)
    workspace_max_m: tuple[float, float, float] = (0.80, 0.25, 0.80)
    joint_velocity_scale: float = bounded(1.0, gt=0.0, le=1.0)
    joint_margin_rad: float = bounded(0.1, ge=0.0, le=0.5)
    torque_scale: float = bounded(1.0, gt=0.0, le=1.0)
    watchdog_timeout_s: float = bounded(0.05, ge=PEER_SILENCE_MIN_S, le=PEER_SILENCE_MAX_S)

    def speed_limit_m_s(self, mode: str) -> float:
        """The reference speed limit in a control mode (TMKT: the lower of the two) [m/s]."""
        if mode == "tmkt":
            return min(self.max_speed_m_s, self.tmkt_max_speed_m_s)
        return self.max_speed_m_s

    def __post_init__(self) -> None:
        check_fields(self)
        for i, (lo, hi) in enumerate(zip(self.workspace_min_m, self.workspace_max_m, strict=True)):
            if not lo < hi:
                raise ConfigError(
                    f"workspace_min_m[{i}] = {lo} must be below workspace_max_m[{i}] = {hi}"
                )
        if not self.axis_range_m[0] < self.axis_range_m[1]:
            raise ConfigError(f"axis_range_m = {self.axis_range_m!r}: must be (lower, upper)")


MOVED_SLAVE_KEYS: Final = {
    "link.watchdog_timeout_s": "the watchdog is a safety setting now: safety.watchdog_timeout_s",
}
"""Keys of earlier slave files → where they went; such a key is refused, naming the new one."""


@dataclass(frozen=True, slots=True)
class SlaveConfig:
    """Everything the patient-side process needs; loaded from TOML by `load_slave_config`."""

    seed: int = bounded(0, ge=0)
    sim: SimConfig = field(default_factory=SimConfig)
    drawer: DrawerConfig = field(default_factory=DrawerConfig)
    patient: PatientConfig = field(default_factory=PatientConfig)
    model_error: ModelErrorConfig = field(default_factory=ModelErrorConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    link: LinkConfig = field(
        default_factory=lambda: LinkConfig(network=NetworkConfig(listen=(DEFAULT_SLAVE_ENDPOINT,)))
    )
    clock: ClockConfig = field(default_factory=ClockConfig)
    passivity: PassivityConfig = field(default_factory=PassivityConfig)
    """Time-domain passivity control of the velocity command (the slave's PC)."""

    def __post_init__(self) -> None:
        check_fields(self)


def slave_config_from_mapping(
    data: dict[str, object], source: str, base_dir: Path | None = None
) -> SlaveConfig:
    """Validate a parsed mapping into a SlaveConfig.

    The TDE stability bound on an explicit M̄ needs the robot's model and is checked where the
    robot is built (:func:`telerehab.robot.bounds.check_tde_bound`), not here.

    With ``link.security`` on, its paths are resolved and the patient's certificate is checked
    (:func:`~telerehab.config.link.secure_link_from_file`).

    Args:
        data: the parsed TOML.
        source: where it came from (a file name), used in error messages.
        base_dir: folder that the ``link.security`` files are taken from (default: the cwd).

    Raises:
        ConfigError: naming the source, field, value and allowed range (a
            ``CertificateError`` for the secure link's files).
    """
    cfg = from_mapping(SlaveConfig, data, source, MOVED_SLAVE_KEYS)
    link = secure_link_from_file(cfg.link, "slave", source, base_dir)
    if link is not cfg.link:
        cfg = dataclasses.replace(cfg, link=link)
    return cfg


def load_slave_config(path: str | Path) -> SlaveConfig:
    """Load and validate a slave TOML file.

    Raises:
        ConfigError: one line naming the file, the field, the value and what is allowed.
    """
    return slave_config_from_mapping(load_toml(path), str(path), Path(path).parent)

