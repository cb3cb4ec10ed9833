"""The world the robot drives in: walls as polygons (metres, world frame) and ray casts.

A polygon of three or more points is closed (last point joined to the first); a
polygon of two points is a single wall segment. The default room is in
``axebot/scenarios/base/plant.toml`` (``[plant.arena] walls``).
"""

from __future__ import annotations

import math

Segment = tuple[float, float, float, float]
OVERLAP_TOLERANCE_M = 1e-12    # what a push-out's rounding leaves is no contact


def segments_of(polygons) -> tuple[Segment, ...]:
    """Every wall segment (x1, y1, x2, y2) of the polygons."""
    out = []
    for poly in polygons:
        pts = list(poly)
        pairs = zip(pts, pts[1:] + pts[:1]) if len(pts) > 2 else zip(pts[:1], pts[1:])
        out.extend((a[0], a[1], b[0], b[1]) for a, b in pairs)
    return tuple(out)


class Arena:
    def __init__(self, polygons):
        self.segments = segments_of(polygons)

    def ray(self, ox: float, oy: float, angle: float) -> float:
        """Distance (m) from (ox, oy) along the heading ``angle`` to the nearest wall; inf if none.

        Ray p + t·d against segment a + s·e: t = ((a−p)×e)/(d×e), s = ((a−p)×d)/(d×e),
        hit when t ≥ 0 and 0 ≤ s ≤ 1.
        """
        dx, dy = math.cos(angle), math.sin(angle)
        best = math.inf
        for x1, y1, x2, y2 in self.segments:
            ex, ey = x2 - x1, y2 - y1
            denom = dx * ey - dy * ex
            if denom == 0.0:
                continue                      # parallel: a grazing ray sees nothing
            ax, ay = x1 - ox, y1 - oy
            t = (ax * ey - ay * ex) / denom
            s = (ax * dy - ay * dx) / denom
            if 0.0 <= t < best and 0.0 <= s <= 1.0:
                best = t
        return best

    def clearance(self, x: float, y: float) -> float:
        """Distance (m) from the point to the nearest wall segment."""
        return min((math.hypot(dx, dy) for dx, dy in self._offsets(x, y)), default=math.inf)

    def overlaps(self, x: float, y: float, radius: float) -> list[tuple[float, float, float]]:
        """Every wall closer than ``radius`` to (x, y): ``(n_x, n_y, depth)`` with n the unit
        normal from the wall's nearest point to the point and depth = radius − distance."""
        out = []
        for dx, dy in self._offsets(x, y):
            distance = math.hypot(dx, dy)
            if radius - distance > OVERLAP_TOLERANCE_M:
                if distance == 0.0:
                    continue                  # centre exactly on a wall: no direction to push
                out.append((dx / distance, dy / distance, radius - distance))
        return out

    def _offsets(self, x: float, y: float):
        """(x, y) minus its nearest point on each segment."""
        for x1, y1, x2, y2 in self.segments:
            ex, ey = x2 - x1, y2 - y1
            length2 = ex * ex + ey * ey
            s = 0.0 if length2 == 0.0 else max(0.0, min(1.0, ((x - x1) * ex + (y - y1) * ey) / length2))
            yield x - x1 - s * ex, y - y1 - s * ey
