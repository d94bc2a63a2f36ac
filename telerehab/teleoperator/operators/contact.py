"""A therapist who keeps pushing once the drawer is open: the stiff-contact condition."""

from __future__ import annotations

from telerehab.teleoperator.operators.base import Operator, OperatorView
from telerehab.teleoperator.operators.therapist import SimulatedTherapist


class KeepPushing(Operator):
    """The simulated therapist, plus a steady push into the drawer's end stop after the motion.

    Once the reference has ended (``therapist.reference.end_s``), the hand adds ``push_n``
    (ramped in over ``ramp_s``) to what the therapist does, up to the therapist's strength:
    the drawer is driven into its end stop and held there, the stiffest contact of the task,
    where a delayed force-reflection loop shows whether it is stable.

    Args:
        therapist: the participant's trial.
        push_n: the extra push [N].
        ramp_s: how long the push takes to build up [s].
    """

    def __init__(self, therapist: SimulatedTherapist, push_n: float = 15.0, ramp_s: float = 0.3):
        self.therapist = therapist
        self.push_n = push_n
        self.ramp_s = ramp_s
        self.reference = therapist.reference

    def reset(self) -> None:
        """A new trial."""
        self.therapist.reset()

    def hand_force_n(self, view: OperatorView) -> float:
        """The therapist's force plus the push once the reference has ended [N]."""
        f = self.therapist.hand_force_n(view)
        late_s = view.time_s - self.reference.end_s
        if late_s > 0.0:
            f += self.push_n * min(1.0, late_s / self.ramp_s)
        fmax = self.therapist.params.max_force_n
        return max(-fmax, min(fmax, f))
