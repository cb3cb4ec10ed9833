"""What a goal is allowed to be: checked where it enters, before anything is sent."""

from __future__ import annotations

import math

from nodes.contract.can_frames import signal_range
from network.errors import UserError

_AXES = (("x", "x", "m"), ("y", "y", "m"), ("theta", "theta", "rad"))


def validate_goal(x: float, y: float, theta: float) -> tuple[float, float, float]:
    """A goal the GoalPose frame can carry exactly, else a one-line UserError."""
    values = (x, y, theta)
    for (label, signal, unit), value in zip(_AXES, values):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise UserError(f"goal {label}={value!r}: coordinates must be numbers in {unit}")
        if not math.isfinite(value):
            raise UserError(f"goal {label}={value}: coordinates must be finite numbers in {unit}")
        low, high = signal_range("GoalPose", signal)
        if not low <= value <= high:
            raise UserError(f"goal {label}={value:g} {unit}: outside what the CAN GoalPose frame carries "
                            f"[{low:g}, {high:g}] {unit}")
    return float(x), float(y), float(theta)
