"""Simulated and replayed operators: the therapist model, its reference trajectory, replays."""

from telerehab.humans.operator import Operator, OperatorView
from telerehab.humans.reference import ReferenceTrajectory, random_reference
from telerehab.humans.replay import Recording, ReplayOperator, load_recording
from telerehab.humans.therapist import (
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
