"""What one robot's rangers see in a world of several: the walls and the other robots.

A robot's base is a disc of ``rim_radius`` (the walls' contact model, plant/contact.py), so
to a ray the other robots are circles. The robot's own disc is left out: its sensors sit
on its rim and look outward. A Scene has the Arena's ``ray`` interface, so the GP2D02
bank casts into it unchanged.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from plant.arena import Arena
from plant.body import RigidBody


def ray_circle(ox: float, oy: float, dx: float, dy: float, cx: float, cy: float, radius: float) -> float:
    """Distance along the unit direction (dx, dy) from (ox, oy) to the circle; inf if missed.

    |m + t d|² = R² with m = o − c: t = −b − √(b² − c₀), b = m·d, c₀ = |m|² − R², the
    nearer root; an origin inside the circle (c₀ < 0) sees it at once, t = 0.
    """
    mx, my = ox - cx, oy - cy
    b = mx * dx + my * dy
    c0 = mx * mx + my * my - radius * radius
    if c0 <= 0.0:
        return 0.0
    if b >= 0.0:
        return math.inf                       # outside and heading away
    disc = b * b - c0
    if disc < 0.0:
        return math.inf
    return -b - math.sqrt(disc)


class Scene:
    def __init__(self, arena: Arena, others: Sequence[RigidBody], radius: float):
        self.arena = arena
        self.others = tuple(others)           # live bodies: a ray sees where they are now
        self.radius = radius

    def ray(self, ox: float, oy: float, angle: float) -> float:
        """Distance (m) from (ox, oy) along ``angle`` to the nearest wall or other robot; inf if none."""
        best = self.arena.ray(ox, oy, angle)
        dx, dy = math.cos(angle), math.sin(angle)
        for body in self.others:
            best = min(best, ray_circle(ox, oy, dx, dy, body.x, body.y, self.radius))
        return best
