"""The paper's two loops (§4, §6) close around this plant with the paper's gains.

A minimal stand-in for the firmware, written here on purpose (the firmware has its own
copy of the kinematics; the plant is never imported by it): wheel PI kp = 0.239,
ki = 0.051 at T_M = 10 ms on encoder speeds, duty out; kinematic PI K_P = 3I,
K_I = 0.002I at T_C = 50 ms (Eq. 4/6) with odometry by Eq. 2 and wheel set-points by
Eq. 7. Speed set-points are limited to 0.5 m/s and 2 rad/s.
"""

import math

from plant import kinematics as k
from plant.model import Plant
from plant.params import base_section

T_M_NS, T_C_EVERY = 10_000_000, 5
KP, KI, kp, ki = 3.0, 0.002, 0.239, 0.051


def closed_loop(reference, seconds):
    """reference(t) → (p, ṗ); returns the true pose and the odometry pose at the end."""
    plant = Plant.from_scenario(base_section(), seed=1)
    r, l = plant.params.wheel.radius, plant.params.body.wheel_distance
    odo, integral, wheel_int = [0.0, 0.0, 0.0], [0.0] * 3, [0.0] * 3
    set_points = [0.0] * 3
    prev = plant.encoder_counts()
    for n in range(int(seconds * 1e9) // T_M_NS):
        t = n * T_M_NS * 1e-9
        if n % T_C_EVERY == 0:
            goal, feed = reference(t)
            e = [g - q for g, q in zip(goal, odo)]
            integral = [a + b * T_C_EVERY * T_M_NS * 1e-9 for a, b in zip(integral, e)]
            u = [KP * a + KI * b + f for a, b, f in zip(e, integral, feed)]
            speed = math.hypot(u[0], u[1])
            if speed > 0.5:
                u[0], u[1] = u[0] * 0.5 / speed, u[1] * 0.5 / speed
            u[2] = max(-2.0, min(2.0, u[2]))
            set_points = list(k.wheel_speeds_from_world(odo[2], l, r, tuple(u)))       # Eq. 7
        counts = plant.encoder_counts()
        w = [(c - p) * 2 * math.pi / plant.counts_per_turn / (T_M_NS * 1e-9) for c, p in zip(counts, prev)]
        prev = counts
        v = k.world_velocity_from_rims(odo[2], l, tuple(r * x for x in w))             # Eq. 2
        odo = [q + dq * T_M_NS * 1e-9 for q, dq in zip(odo, v)]
        for i in range(3):
            err = set_points[i] - w[i]
            wheel_int[i] += err
            duty = kp * err + ki * wheel_int[i]
            if abs(duty) > 1.0:                       # clamp with anti-windup
                wheel_int[i] -= err
                duty = math.copysign(1.0, duty)
            plant.set_duty_signed(i, duty)
        plant.advance_to((n + 1) * T_M_NS)
    return plant.pose(), odo


def test_point_stabilisation_reaches_2_3_4():
    """§6.1: goal [2 m, 3 m, 4 rad]."""
    pose, odo = closed_loop(lambda t: ((2.0, 3.0, 4.0), (0.0, 0.0, 0.0)), 20.0)
    assert math.hypot(odo[0] - 2.0, odo[1] - 3.0) < 0.02 and abs(odo[2] - 4.0) < 0.02
    assert math.hypot(pose[0] - 2.0, pose[1] - 3.0) < 0.05 and abs(pose[2] - 4.0) < 0.05


def test_circle_tracking_stays_on_the_2m_circle():
    """§6.2: 2 m circle at 0.2 rad/s, θ fixed at π/2 (Eq. 8 with the y typo fixed),
    starting at the origin: the robot joins the circle and stays within 5 cm of it."""
    def circle(t):
        a = math.pi / 2 + 0.2 * t
        return ((2 * math.cos(a), 2 * math.sin(a), math.pi / 2),
                (-0.4 * math.sin(a), 0.4 * math.cos(a), 0.0))
    pose, _ = closed_loop(circle, 25.0)
    (gx, gy, _), _ = circle(25.0)
    assert abs(math.hypot(pose[0], pose[1]) - 2.0) < 0.05
    assert math.hypot(pose[0] - gx, pose[1] - gy) < 0.1
    assert abs(pose[2] - math.pi / 2) < 0.05
