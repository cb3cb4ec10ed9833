"""What a goal is allowed to be: checked where it enters, before anything is sent."""

from __future__ import annotations

from network.errors import UserError
from network.participant import Participant
from nodes.contract.can_frames import signal_range

_AXES = (("x", "x", "m"), ("y", "y", "m"), ("theta", "theta", "rad"))


def validate_goal(x: float, y: float, theta: float) -> tuple[float, float, float]:
    """A goal the GoalPose frame can carry exactly, else a one-line UserError."""
    values = Participant.validate_goal(x, y, theta)
    for (label, signal, unit), value in zip(_AXES, values):
        low, high = signal_range("GoalPose", signal)
        if not low <= value <= high:
            raise UserError(f"goal {label}={value:g} {unit}: outside what the CAN GoalPose frame carries "
                            f"[{low:g}, {high:g}] {unit}")
    return values
