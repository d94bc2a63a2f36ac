"""The operator a master config asks for: a simulated therapist drawn from the seed, or a replay."""

from __future__ import annotations

from telerehab.config.master import MasterConfig
from telerehab.seeding import stream_rng
from telerehab.teleoperator.operators.base import Operator
from telerehab.teleoperator.operators.contact import KeepPushing
from telerehab.teleoperator.operators.reference import random_reference
from telerehab.teleoperator.operators.replay import ReplayOperator, load_recording
from telerehab.teleoperator.operators.therapist import (
    SimulatedTherapist,
    sample_participant,
    sample_trial,
)


def build_therapist(
    cfg: MasterConfig, *, participant: int = 0, trial: int = 0
) -> SimulatedTherapist:
    """The simulated therapist of a session: participant and trial drawn from the seed.

    Args:
        cfg: the master configuration (seed, population, timestep).
        participant: participant number (its parameters and its reference trajectory).
        trial: trial number (the trial-to-trial variation and the motor noise).

    Returns:
        The therapist.
    """
    seed = cfg.seed
    person = sample_participant(stream_rng(seed, "participant", participant), cfg.therapist)
    params = sample_trial(person, stream_rng(seed, "trial", participant, trial))
    reference = random_reference(
        stream_rng(seed, "reference", participant), cfg.therapist.reference
    )
    noise = stream_rng(seed, "motor_noise", participant, trial)
    return SimulatedTherapist(params, reference, noise, cfg.timestep_s)


def build_operator(cfg: MasterConfig, *, participant: int = 0, trial: int = 0) -> Operator:
    """The operator the config asks for (simulated therapist or replay).

    Raises:
        ConfigError, DatasetError: the replay file is missing or malformed.
    """
    if cfg.operator == "replay":
        recording = load_recording(cfg.replay.path, cfg.replay.kind)
        return ReplayOperator(recording, cfg.replay)
    therapist = build_therapist(cfg, participant=participant, trial=trial)
    if cfg.push_after_reference_n > 0.0:
        return KeepPushing(therapist, push_n=cfg.push_after_reference_n)
    return therapist
