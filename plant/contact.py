"""Contact: the arena's walls stop the body (docs/plant.md "Walls"), and robots of a
world stop each other (docs/plant.md "Several robots").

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

Two robots are two such discs: :func:`resolve_body_contacts` pushes an overlapping pair
apart along the line of centres (shared by mass) and applies the same normal and friction
impulses, equal and opposite, at their one contact point, so momentum is conserved.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from itertools import combinations

from plant.arena import OVERLAP_TOLERANCE_M, Arena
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


def _world_velocity(b: RigidBody) -> tuple[float, float]:
    """The centre's velocity in the world frame, where the impulses are worked out."""
    c, s = math.cos(b.theta), math.sin(b.theta)
    return c * b.u - s * b.v, s * b.u + c * b.v


def _set_world_velocity(b: RigidBody, vx: float, vy: float) -> None:
    c, s = math.cos(b.theta), math.sin(b.theta)
    b.u, b.v = c * vx + s * vy, -s * vx + c * vy


def _resolve(b: RigidBody, nx: float, ny: float, depth: float, radius: float, e: float, mu: float,
             rest_speed: float) -> None:
    b.x += nx * depth
    b.y += ny * depth
    vx, vy = _world_velocity(b)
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
    _set_world_velocity(b, vx, vy)


def resolve_body_contacts(bodies: Sequence[RigidBody], radius: float, restitution: float,
                          friction: float, rest_speed: float = 0.0) -> list[int]:
    """Resolve every pair of discs (each of ``radius``) that overlap; returns how many
    contacts each body took part in, in the order of ``bodies``."""
    contacts = [0] * len(bodies)
    reach2 = (2.0 * radius) ** 2
    for _ in range(SWEEPS):
        found = False
        for i, j in combinations(range(len(bodies)), 2):
            a, b = bodies[i], bodies[j]
            dx, dy = b.x - a.x, b.y - a.y
            d2 = dx * dx + dy * dy
            if d2 >= reach2:
                continue                                     # the usual case: no square root
            distance = math.sqrt(d2)
            depth = 2.0 * radius - distance
            if depth <= OVERLAP_TOLERANCE_M or distance == 0.0:
                continue                                     # rounding, or no direction to push
            _resolve_pair(a, b, dx / distance, dy / distance, depth, radius, restitution, friction, rest_speed)
            contacts[i] += 1
            contacts[j] += 1
            found = True
        if not found:
            break
    return contacts


def _resolve_pair(a: RigidBody, b: RigidBody, nx: float, ny: float, depth: float, radius: float,
                  e: float, mu: float, rest_speed: float) -> None:
    """Discs a and b touching at a + R n (n the unit vector from a's centre to b's)."""
    share_a = b.m_t / (a.m_t + b.m_t)                        # the lighter body moves more; equal: half each
    a.x -= nx * depth * share_a
    a.y -= ny * depth * share_a
    b.x += nx * depth * (1.0 - share_a)
    b.y += ny * depth * (1.0 - share_a)
    avx, avy = _world_velocity(a)
    bvx, bvy = _world_velocity(b)
    tx, ty = -ny, nx
    v_n = (bvx - avx) * nx + (bvy - avy) * ny                # r_a = R n, r_b = −R n are along n: no ω term
    if v_n >= 0.0:
        return                                               # separating or resting: no impulse
    if -v_n < rest_speed:
        e = 0.0                                              # resting: one robot pushing another
    j_n = -(1.0 + e) * v_n / (1.0 / a.m_t + 1.0 / b.m_t)
    # slip of b's rim past a's: ω_a × r_a = ω_a R t and ω_b × r_b = −ω_b R t
    slip = (bvx - avx) * tx + (bvy - avy) * ty - radius * (a.omega + b.omega)
    k = 1.0 / a.m_t + 1.0 / b.m_t + radius * radius * (1.0 / a.j_t + 1.0 / b.j_t)
    j_t = max(-mu * j_n, min(mu * j_n, -slip / k))
    # b takes +(J_n n + J_t t), a the opposite, at the one contact point
    px, py = j_n * nx + j_t * tx, j_n * ny + j_t * ty
    _set_world_velocity(a, avx - px / a.m_t, avy - py / a.m_t)
    _set_world_velocity(b, bvx + px / b.m_t, bvy + py / b.m_t)
    a.omega -= radius * j_t / a.j_t                          # r_a × (−J_t t) = −R J_t
    b.omega -= radius * j_t / b.j_t                          # r_b × (+J_t t) = −R J_t
