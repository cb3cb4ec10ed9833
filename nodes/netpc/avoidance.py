"""Obstacle avoidance on the NetPC: a carrot on the line to the goal, and "keep right".

The PSoC's point stabilisation drives at a speed proportional to the error (K_P = 3/s,
until a wheel reaches its limit, about 1.1 m/s), so a goal 3 m away would be approached
at full speed. While a goal is active the agent sends instead a *carrot*: the point at
most ``carrot_m`` ahead of the robot on the line to the goal (speed ≈ K_P·carrot_m), and
the goal itself once nearer than that. The GP2D02 bytes come every 75–100 ms and see
10–80 cm, so the speed has to leave the rule that much time to act.

The rule, evaluated on every odometry and every ranges message: a sensor within
``cone_deg`` of the direction of travel (body frame) whose hit point lies in the corridor
the robot sweeps (``corridor_m`` either side of its path), less than ``trigger_m`` ahead of
the rim and nearer than the goal, starts a *detour*: the waypoint ``ahead_m`` along the
line to the goal and ``offset_m`` to its right ("keep right"), or to its left when the
sensor that saw it looks right of the direction of travel (by more than half the sensors'
spacing: the obstacle is then mostly on the right). Every robot keeping right of what is
straight ahead, two meeting head-on pass each other. The detour ends when the waypoint is reached (``reach_m``) or
after ``timeout_s``; then the carrot heads for the goal again, and a post still in the way
starts the next detour from there. Everything is a function of the messages received:
no clock, no randomness.

Everything here is in the world frame; the agent moves the targets into the odometry
frame when it sends them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from network import fleet
from network.errors import ConfigError
from network.scenario import check_keys, require_number
from plant import params as plant_params
from plant.sensors.gp2d02 import distance_cm

Pose = tuple[float, float, float]

# key: (default, minimum, maximum); the defaults are tuned on axebot/scenarios/post.toml
NUMBERS = {
    "carrot_m": (0.15, 0.02, 2.0),
    "trigger_m": (0.45, 0.05, 0.8),     # the GP2D02 read 10-80 cm
    "cone_deg": (50.0, 0.0, 90.0),      # 50: the sensor ahead and its two neighbours at 45 deg
    "corridor_m": (0.15, 0.0, 1.0),     # the 0.09 m rim and a margin
    "ahead_m": (0.3, 0.0, 2.0),
    "offset_m": (0.5, 0.05, 2.0),
    "reach_m": (0.1, 0.01, 1.0),
    "timeout_s": (4.0, 0.1, 60.0),
}
KEYS = ("enabled", *NUMBERS)
# a carrot that moved less than this is not resent: a standing robot sends nothing
RESEND_M = 0.01


@dataclass(frozen=True)
class AvoidanceParams:
    enabled: bool
    carrot_m: float
    trigger_m: float
    cone_deg: float
    corridor_m: float
    ahead_m: float
    offset_m: float
    reach_m: float
    timeout_s: float


def read_params(scenario: dict[str, Any]) -> AvoidanceParams:
    """``[fleet.avoidance]``, checked; ``enabled`` defaults to true for a fleet of more than
    one robot and false for one, so a one-robot run is what it was."""
    robot = scenario.get("robot")
    # robot_count also refuses a [fleet] that is not a table
    count = robot["count"] if isinstance(robot, dict) and "count" in robot else fleet.robot_count(scenario)
    table = scenario.get("fleet", {}).get("avoidance", {})
    if not isinstance(table, dict):
        raise ConfigError("fleet.avoidance: expected a table")
    check_keys(table, KEYS, "fleet.avoidance")
    enabled = table.get("enabled", count > 1)
    if not isinstance(enabled, bool):
        raise ConfigError(f"fleet.avoidance.enabled: expected true or false, got {enabled!r}")
    values = {key: float(require_number(table.get(key, default), f"fleet.avoidance.{key}", minimum=low, maximum=high))
              for key, (default, low, high) in NUMBERS.items()}
    return AvoidanceParams(enabled=enabled, **values)


class Avoidance:
    """The rule's state for one robot. ``goal``, ``odometry`` and ``ranges`` return the
    world-frame target to send now, or None when the last one sent still stands."""

    def __init__(self, p: AvoidanceParams, scenario: dict[str, Any]) -> None:
        self.p = p
        # the sensors as the plant models them: one source for the curve, the mounts, the rim
        plant = plant_params.read(scenario["plant"] if "plant" in scenario else plant_params.base_section())
        self.sensor = plant.gp2d02
        self.rim_m = plant.body.rim_radius
        self.mounts = tuple(math.radians(a) for a in self.sensor.mount_angles_deg)
        self.ranges_m: list[float | None] = [None] * len(self.mounts)   # from the rim; None: nothing seen
        self.pose: Pose | None = None
        self.target: Pose | None = None                                 # the user's goal
        self.waypoint: tuple[float, float] | None = None
        self.detour_since_ns = 0
        self.last_trigger: dict[str, Any] | None = None
        self.sent: Pose | None = None
        self.state = "idle"

    # -- inputs ------------------------------------------------------------------
    def goal(self, t_ns: int, goal: Pose, pose: Pose) -> Pose:
        """A new goal from where the robot is: always sent at once (as its carrot)."""
        self.target, self.waypoint, self.state, self.sent, self.pose = goal, None, "direct", None, pose
        return self._step(t_ns)

    def clear(self) -> None:
        """A stop or a trajectory: no goal to steer for."""
        self.target, self.waypoint, self.sent, self.state = None, None, None, "idle"

    def odometry(self, t_ns: int, pose: Pose) -> Pose | None:
        self.pose = pose
        return self._step(t_ns)

    def ranges(self, t_ns: int, raw: list[int]) -> Pose | None:
        self.ranges_m = [None if (cm := distance_cm(b, self.sensor)) is None else cm / 100.0 for b in raw]
        return self._step(t_ns)

    # -- the rule ----------------------------------------------------------------
    def _step(self, t_ns: int) -> Pose | None:
        if self.target is None or self.pose is None:
            return None
        x, y, _ = self.pose
        if self.state == "detour":
            wx, wy = self.waypoint
            if math.hypot(wx - x, wy - y) <= self.p.reach_m or \
                    t_ns - self.detour_since_ns >= int(round(self.p.timeout_s * 1e9)):
                self.state, self.waypoint = "direct", None
        if self.state == "direct":
            gx, gy, _ = self.target
            hit = self._obstacle((gx, gy))
            if hit is not None:
                self._start_detour(t_ns, hit)
        aim = self.waypoint if self.state == "detour" else self.target[:2]
        return self._send(self._carrot(aim))

    def _obstacle(self, aim: tuple[float, float]) -> tuple[int, float, float] | None:
        """The nearest sensor reading in the way to ``aim``: (sensor, range from the rim,
        its angle from the direction of travel, counter-clockwise)."""
        x, y, theta = self.pose
        dx, dy = aim[0] - x, aim[1] - y
        to_aim = math.hypot(dx, dy)
        if to_aim <= self.rim_m:
            return None
        travel = math.atan2(dy, dx) - theta                  # direction of travel, body frame
        cone = math.radians(self.p.cone_deg)
        best = None
        for k, (mount, r) in enumerate(zip(self.mounts, self.ranges_m)):
            if r is None:
                continue
            off = math.remainder(mount - travel, math.tau)
            reach = self.rim_m + r                           # hit point, from the robot's centre
            along, across = reach * math.cos(off), abs(reach * math.sin(off))
            if abs(off) <= cone and across <= self.p.corridor_m and along - self.rim_m < self.p.trigger_m \
                    and reach < to_aim and (best is None or r < best[1]):
                best = (k, r, off)
        return best

    def _start_detour(self, t_ns: int, hit: tuple[int, float, float]) -> None:
        x, y, _ = self.pose
        gx, gy, _ = self.target
        d = math.hypot(gx - x, gy - y)
        ux, uy = (gx - x) / d, (gy - y) / d
        right = hit[2] >= -math.pi / len(self.mounts)
        side = self.p.offset_m if right else -self.p.offset_m
        # right of the direction of travel is (uy, -ux)
        self.waypoint = (x + self.p.ahead_m * ux + side * uy, y + self.p.ahead_m * uy - side * ux)
        self.state, self.detour_since_ns = "detour", t_ns
        self.last_trigger = {"t_s": t_ns / 1e9, "sensor": hit[0], "range_m": round(hit[1], 3),
                             "side": "right" if right else "left"}

    def _carrot(self, aim: tuple[float, float]) -> Pose:
        """``aim`` if nearer than carrot_m, else the point carrot_m towards it; the goal's heading."""
        x, y, _ = self.pose
        theta = self.target[2]
        dx, dy = aim[0] - x, aim[1] - y
        d = math.hypot(dx, dy)
        if d <= self.p.carrot_m:
            return (aim[0], aim[1], theta)
        return (x + dx * self.p.carrot_m / d, y + dy * self.p.carrot_m / d, theta)

    def _send(self, target: Pose) -> Pose | None:
        at_aim = self.state == "direct" and target == self.target
        if self.sent is not None and (target == self.sent or
                                      (not at_aim and math.dist(target[:2], self.sent[:2]) < RESEND_M)):
            return None
        self.sent = target
        return target

    def status(self) -> dict[str, Any]:
        return {"state": self.state,
                "waypoint": None if self.waypoint is None else list(self.waypoint),
                "target_sent": None if self.sent is None else list(self.sent),
                "last_trigger": self.last_trigger}
