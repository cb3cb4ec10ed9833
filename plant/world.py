"""A world of several AxeBots: N plants in one arena, stepped together (docs/plant.md,
"Several robots").

Every robot is a whole ``Plant`` (its own drives, sensors and noise streams); the world
only steps them on the shared grid and resolves what one plant cannot see alone, the
robots touching each other. One step of the world: every body integrates the step, then
the robot–robot contacts, then each body's walls (last, so no body ends inside a wall).
A window edge off the grid gives every body the same partial step, as ``Plant.advance_to``
does for one. A world of one robot is bit for bit a lone Plant.

Robots are numbered from 1, as in the fleet (network/fleet.py).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from network.errors import ConfigError
from network.fleet import start_poses
from network.scenario import section
from plant.contact import resolve_body_contacts
from plant.model import Plant, check_forward
from plant.noise import robot_seed
from plant.params import PlantParams, read
from plant.scene import Scene

ORIGIN = (0.0, 0.0, 0.0)


class World:
    @classmethod
    def from_scenario(cls, scenario: dict[str, Any], seed: int) -> "World":
        """``scenario["plant"]`` for every robot, the fleet's start poses; ConfigError on a bad key."""
        return cls(read(section(scenario, "plant")), start_poses(scenario), seed)

    def __init__(self, params: PlantParams, poses: Sequence[tuple[float, float, float]], seed: int):
        if not poses:
            raise ValueError("a world needs at least one robot")
        self.params = params
        self.step_ns = params.step_ns
        self.robots = tuple(Plant(params, robot_seed(seed, k)) for k in range(1, len(poses) + 1))
        for plant, pose in zip(self.robots, poses):
            # a new plant stands at the origin; placing it there again would take one more
            # compass reading (a noise draw) and change a one-robot run's bytes
            if tuple(pose) != ORIGIN:
                plant.set_pose(*pose)
        self.robot_contacts = [0] * len(self.robots)
        radius = params.body.rim_radius
        _check_start(poses, radius, self.robots[0].arena)
        bodies = [p.body for p in self.robots]
        for plant in self.robots:
            plant.scene = Scene(plant.arena, [b for b in bodies if b is not plant.body], radius)

    def __len__(self) -> int:
        return len(self.robots)

    @property
    def t_ns(self) -> int:
        return self.robots[0].t_ns           # every robot is always at the same instant

    def robot(self, k: int) -> Plant:
        """Robot k (1-based)."""
        if isinstance(k, bool) or not isinstance(k, int) or not 1 <= k <= len(self.robots):
            raise ValueError(f"robot {k!r}: must be 1..{len(self.robots)}")
        return self.robots[k - 1]

    def advance_to(self, t_ns: int) -> None:
        """Integrate every robot from now to t_ns with its inputs held."""
        check_forward(self.t_ns, t_ns)
        arena = self.params.arena
        radius = self.params.body.rim_radius
        bodies = [p.body for p in self.robots]
        several = len(self.robots) > 1
        while self.t_ns < t_ns:
            end = self.robots[0].step_end(t_ns)
            for plant in self.robots:
                plant.integrate_step(end)
            if several:
                counts = resolve_body_contacts(bodies, radius, arena.restitution, arena.wall_friction,
                                               arena.rest_speed)
                for i, n in enumerate(counts):
                    self.robot_contacts[i] += n
            for plant in self.robots:
                plant.finish_step()

    def gp2d02_latch(self, k: int, i: int, t_ns: int) -> int:
        """Robot k's sensor i starts a measurement at t: the ray sees walls and other robots."""
        return self.robot(k).gp2d02_latch(i, t_ns)


def _check_start(poses: Sequence[tuple[float, float, float]], radius: float, arena: Any) -> None:
    """No robot may start overlapping another or a wall: the first contact resolution would
    fling them apart, which no start of a real run does."""
    for k, (x, y, _) in enumerate(poses, 1):
        if arena.clearance(x, y) < radius:
            raise ConfigError(f"fleet.start[{k - 1}]: robot {k} at ({x:g}, {y:g}) m overlaps a wall "
                              f"(its rim radius is {radius:g} m)")
        for j, (xj, yj, _) in enumerate(poses[:k - 1], 1):
            if math.hypot(x - xj, y - yj) < 2 * radius:
                raise ConfigError(f"fleet.start: robots {j} and {k} overlap at the start (centres "
                                  f"{math.hypot(x - xj, y - yj):.3f} m apart, rims need {2 * radius:g} m)")
