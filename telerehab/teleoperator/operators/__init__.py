"""Simulated and replayed operators: the therapist model, its reference trajectory, replays."""

from telerehab.teleoperator.operators.base import Operator, OperatorView
from telerehab.teleoperator.operators.reference import ReferenceTrajectory, random_reference
from telerehab.teleoperator.operators.replay import Recording, ReplayOperator, load_recording
from telerehab.teleoperator.operators.therapist import (
    SimulatedTherapist,
    TherapistParams,
    sample_participant,
    sample_trial,
)

__all__ = [
    "Operator",
    "OperatorView",
    "Recording",
    "ReferenceTrajectory",
    "ReplayOperator",
    "SimulatedTherapist",
    "TherapistParams",
    "load_recording",
    "random_reference",
    "sample_participant",
    "sample_trial",
]
