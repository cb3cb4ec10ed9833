"""The world frame and a robot's odometry frame.

The PSoC integrates its odometry from (0, 0, 0) where the robot was placed; in a fleet,
robot K is placed at ``robot.start = [x, y, θ]`` of the world (network/fleet.py). Users
speak the world frame (missions, ``axebot goal``, status, telemetry.csv); the PSoC speaks
its odometry frame. This is the one place that turns one into the other.
"""

from __future__ import annotations

import math
from typing import Any

from network.errors import ConfigError

Pose = tuple[float, float, float]


class OdometryFrame:
    """World pose = start ∘ odometry pose: rotate by the start heading, then shift."""

    def __init__(self, start: Pose = (0.0, 0.0, 0.0)) -> None:
        self.start = tuple(float(v) for v in start)
        # at the origin nothing is computed, so a one-robot run stays byte-identical
        self.identity = self.start == (0.0, 0.0, 0.0)
        self._cos, self._sin = math.cos(self.start[2]), math.sin(self.start[2])

    def to_world(self, pose: Pose) -> Pose:
        if self.identity:
            return pose
        x, y, theta = pose
        sx, sy, sth = self.start
        return (sx + self._cos * x - self._sin * y, sy + self._sin * x + self._cos * y, theta + sth)

    def to_odometry(self, pose: Pose) -> Pose:
        if self.identity:
            return pose
        x, y, theta = pose
        sx, sy, sth = self.start
        dx, dy = x - sx, y - sy
        return (self._cos * dx + self._sin * dy, -self._sin * dx + self._cos * dy, theta - sth)


def start_pose(scenario: dict[str, Any]) -> Pose:
    """``robot.start`` of the per-robot scenario view (absent: one robot, at the origin)."""
    robot = scenario.get("robot", {})
    start = robot.get("start", (0.0, 0.0, 0.0)) if isinstance(robot, dict) else None
    if not isinstance(start, (list, tuple)) or len(start) != 3 or \
            not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in start):
        raise ConfigError(f"robot.start: expected [x_m, y_m, theta_rad], got {start!r}")
    return tuple(float(v) for v in start)
