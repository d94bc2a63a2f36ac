"""What every operator implements: a hand force on the handle from what the person perceives."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import NamedTuple


class OperatorView(NamedTuple):
    """What the person holding the handle perceives at one tick.

    An immutable named tuple: one is built per tick, and a tuple costs a third of a frozen
    dataclass to build.

    Everything is in task (drawer) coordinates along the task axis, positive opening, 0 = the
    closed drawer: in RMKT the handle is the slave's end-effector and these are its own values;
    in TMKT the handle is the master's and the path maps it with the position scale first
    (``ForceReflection.to_slave_position_m``), so an operator never knows the scaling nor which
    handle it holds. The force an operator returns is the physical force on that handle.

    Attributes:
        time_s: time since the trial started in [s].
        handle_position_m: where the handle the person holds is, in [m] (felt, not delayed).
        handle_velocity_m_s: its velocity in [m/s].
        seen_drawer_m: the drawer opening as displayed to the person now, in [m]: the drawer
            itself in RMKT, the latest slave feedback in TMKT (already as old as the link made
            it); None while nothing has been displayed yet (no feedback has arrived).
    """

    time_s: float
    handle_position_m: float
    handle_velocity_m_s: float
    seen_drawer_m: float | None


class Operator(ABC):
    """Someone (or something) that holds the handle and pushes on it each tick."""

    @abstractmethod
    def reset(self) -> None:
        """Start a new trial: forget everything perceived so far."""

    @abstractmethod
    def hand_force_n(self, view: OperatorView) -> float:
        """The hand's force on the handle along the task axis this tick, in [N] (+ opening).

        Called exactly once per tick, in tick order, with one ``view`` per tick.
        """
