"""The paper's kinematic model as the firmware computes it (Eq. 1, 2 and 7).

``P(θ)`` maps wheel rim speeds ``R·φ̇`` to world-frame body velocities (Eq. 2,
see reference/plant.md §1 for why the right-hand side is rim speed), and its
inverse gives the wheel speeds that produce a commanded velocity (Eq. 7). This
is the firmware's own copy: the PSoC never sees the plant's code.
"""

from __future__ import annotations

import math

SQRT3 = math.sqrt(3.0)


def forward(theta: float, l_m: float, rim_mps: tuple[float, float, float]) -> tuple[float, float, float]:
    """Eq. 1–2: ``[v_x, v_y, θ̇] = P(θ)·[v_1, v_2, v_3]`` with ``v_i = R·φ̇_i``."""
    c, s = math.cos(theta), math.sin(theta)
    v1, v2, v3 = rim_mps
    vx = (-2 * c / 3) * v1 + ((SQRT3 * c - 3 * s) / (3 * SQRT3)) * v2 + ((SQRT3 * c + 3 * s) / (3 * SQRT3)) * v3
    vy = (-2 * s / 3) * v1 + ((SQRT3 * s + 3 * c) / (3 * SQRT3)) * v2 + ((SQRT3 * s - 3 * c) / (3 * SQRT3)) * v3
    omega = (v1 + v2 + v3) / (3 * l_m)
    return vx, vy, omega


def inverse(theta: float, l_m: float, velocity: tuple[float, float, float]) -> tuple[float, float, float]:
    """``P⁻¹(θ)·[v_x, v_y, θ̇]``: the rim speed of each wheel (reference/plant.md §1)."""
    vx, vy, omega = velocity
    return (math.cos(theta + math.pi) * vx + math.sin(theta + math.pi) * vy + l_m * omega,
            math.cos(theta + math.pi / 3) * vx + math.sin(theta + math.pi / 3) * vy + l_m * omega,
            math.cos(theta - math.pi / 3) * vx + math.sin(theta - math.pi / 3) * vy + l_m * omega)


def wheel_setpoints(theta: float, l_m: float, r_m: float, u: tuple[float, float, float],
                    limit_radps: float) -> tuple[tuple[float, float, float], float]:
    """Eq. 7, ``φ̇ = (1/R)·P⁻¹(θ)·u``, scaled as a vector to the wheel limit.

    Scaling all three wheels by one factor keeps the direction of motion; clipping
    each wheel alone would bend the path. Returns the set-points and the factor
    (1.0 when no wheel exceeds ``limit_radps``).
    """
    rims = inverse(theta, l_m, u)
    speeds = tuple(v / r_m for v in rims)
    peak = max(abs(w) for w in speeds)
    scale = 1.0 if peak <= limit_radps else limit_radps / peak
    return (speeds[0] * scale, speeds[1] * scale, speeds[2] * scale), scale
