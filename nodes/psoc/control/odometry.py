"""Dead reckoning from the wheel encoders (§4.3: Eq. 2, integrated).

Each motor-control period the wheel angle increments Δφ_i come from the
quadrature decoders; ``R·Δφ_i`` are rim displacements, and Eq. 2 evaluated at the
mid-period heading turns them into a world-frame displacement.
"""

from __future__ import annotations

from dataclasses import dataclass

from nodes.psoc.control.kinematics import forward


@dataclass
class Odometry:
    r_m: float
    l_m: float
    x_m: float = 0.0
    y_m: float = 0.0
    theta_rad: float = 0.0

    def update(self, dphi_rad: tuple[float, float, float]) -> None:
        rims = tuple(self.r_m * d for d in dphi_rad)
        dtheta = sum(rims) / (3 * self.l_m)
        dx, dy, _ = forward(self.theta_rad + dtheta / 2, self.l_m, rims)
        self.x_m += dx
        self.y_m += dy
        self.theta_rad += dtheta

    @property
    def pose(self) -> tuple[float, float, float]:
        return self.x_m, self.y_m, self.theta_rad
