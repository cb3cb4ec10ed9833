"""The high-level loop of §4: PI position control in the world frame.

Point stabilisation (Eq. 3–4): ``u = K_P·e + K_I·∫e`` with ``e = p_ref − p``.
Trajectory tracking (Eq. 5–6) adds the reference's derivative ``ṗ(t)`` as a
feed-forward term. K_P and K_I are diagonal (the paper uses 3·I and 0.002·I);
the integral is the rectangle sum over the controller period T_C.
"""

from __future__ import annotations

from dataclasses import dataclass, field

Vec3 = tuple[float, float, float]


@dataclass
class KinematicPI:
    kp: Vec3
    ki: Vec3
    period_s: float
    integral: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])

    def reset(self) -> None:
        self.integral = [0.0, 0.0, 0.0]

    def update(self, reference: Vec3, pose: Vec3, feed_forward: Vec3 = (0.0, 0.0, 0.0)) -> Vec3:
        """One iteration: Eq. 4 (or Eq. 6 with ``feed_forward = ṗ(t)``), world frame."""
        u = []
        for axis in range(3):
            error = reference[axis] - pose[axis]          # Eq. 3 / Eq. 5
            self.integral[axis] += error * self.period_s
            u.append(self.kp[axis] * error + self.ki[axis] * self.integral[axis] + feed_forward[axis])
        return u[0], u[1], u[2]
