"""Wall contact: the arena's walls stop the body (docs/plant.md "Walls").

The base is a disc of radius ``rim_radius`` (the 180 mm cylinder); a wall is a segment.
After every integration step each wall the disc overlaps is resolved at once, as an
impulse at the contact point, the usual rigid-body contact of a time-stepping simulator:

- the centre is pushed out along the contact normal ``n`` (from the wall's nearest point
  to the centre) until it is exactly ``rim_radius`` from the wall, so the ground truth
  never crosses a wall;
- a centre velocity into the wall, ``v·n < 0``, is reflected with the restitution ``e``:
  normal impulse ``J_n = −(1 + e) M_t (v·n)``; below ``rest_speed`` the contact is resting
  (``e = 0``), so a drive pushing on a wall does not make the body chatter;
- the contact point's slip along the wall, ``s = (v + ω × r_c)·t = v·t − ω R`` with
  ``r_c = −R n`` and ``t = (−n_y, n_x)``, is opposed by Coulomb friction: tangential
  impulse ``J_t = clamp(−s / k, ±μ J_n)`` with ``k = 1/M_t + R²/J_t`` (the impulse that
  would stop the slip), giving ``Δv = J_t t / M_t`` and ``Δω = −R J_t / J_t``: it slows
  the slide and spins the body as a rim rubbing a wall would.

The wheels are bound to the body (no slip, reference §7), so a stopped body stalls them:
their motors draw up to the bridge's current limit while the robot pushes on a wall, as
on the real robot. Velocities are the body's (u, v) in its own frame; the impulses are
worked out in the world frame.
"""

from __future__ import annotations

import math

from plant.arena import Arena
from plant.body import RigidBody

# corners and pockets: a resolution can push into a second wall; a few sweeps settle it
SWEEPS = 3


def resolve_wall_contacts(body: RigidBody, arena: Arena, radius: float, restitution: float,
                          friction: float, rest_speed: float = 0.0) -> int:
    """Resolve every wall the disc overlaps; returns how many contacts were resolved."""
    contacts = 0
    for _ in range(SWEEPS):
        found = False
        for normal_x, normal_y, depth in arena.overlaps(body.x, body.y, radius):
            _resolve(body, normal_x, normal_y, depth, radius, restitution, friction, rest_speed)
            contacts += 1
            found = True
        if not found:
            break
    return contacts


def _resolve(b: RigidBody, nx: float, ny: float, depth: float, radius: float, e: float, mu: float,
             rest_speed: float) -> None:
    b.x += nx * depth
    b.y += ny * depth
    c, s = math.cos(b.theta), math.sin(b.theta)
    vx, vy = c * b.u - s * b.v, s * b.u + c * b.v          # world velocity of the centre
    v_n = vx * nx + vy * ny
    if v_n >= 0.0:
        return                                           # separating or resting: no impulse
    if -v_n < rest_speed:
        e = 0.0                                          # resting contact: a drive pushing on the wall
    tx, ty = -ny, nx
    j_n = -(1.0 + e) * b.m_t * v_n
    slip = vx * tx + vy * ty - b.omega * radius          # (ω × r_c)·t = −ω R for r_c = −R n
    k = 1.0 / b.m_t + radius * radius / b.j_t
    j_t = max(-mu * j_n, min(mu * j_n, -slip / k))
    vx += (j_n * nx + j_t * tx) / b.m_t
    vy += (j_n * ny + j_t * ty) / b.m_t
    b.omega -= radius * j_t / b.j_t                       # angular impulse r_c × (J_t t), r_c × t = −R
    b.u, b.v = c * vx + s * vy, -s * vx + c * vy
