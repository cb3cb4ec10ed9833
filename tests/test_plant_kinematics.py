"""The paper's Eq. 1, 2 and 7 as implemented in plant/kinematics.py, and the plant obeying them."""

import math

from hypothesis import given, strategies as st

from plant import kinematics as k
from plant.model import Plant
from plant.params import base_section, with_values

angles = st.floats(-20.0, 20.0, allow_nan=False)
lengths = st.floats(0.02, 0.5, allow_nan=False)


def matmul(a, b):
    return [[sum(a[i][m] * b[m][j] for m in range(3)) for j in range(3)] for i in range(3)]


@given(angles, lengths)
def test_p_times_p_inverse_is_identity(theta, l):
    for product in (matmul(k.p_matrix(theta, l), k.p_inverse(theta, l)),
                    matmul(k.p_inverse(theta, l), k.p_matrix(theta, l))):
        for i in range(3):
            for j in range(3):
                assert math.isclose(product[i][j], 1.0 if i == j else 0.0, abs_tol=1e-12)


def test_eq1_entries_at_theta_zero_as_printed():
    """Eq. 1 at θ = 0: first row (−2/3, 1/3, 1/3), second (0, 1/√3, −1/√3), third 1/(3l)."""
    l = 0.08
    p = k.p_matrix(0.0, l)
    expected = ((-2 / 3, 1 / 3, 1 / 3), (0.0, 1 / math.sqrt(3), -1 / math.sqrt(3)), (1 / (3 * l),) * 3)
    for row, want in zip(p, expected):
        for got, w in zip(row, want):
            assert math.isclose(got, w, abs_tol=1e-12)


def test_drive_directions_match_reference():
    """Wheels drive along β = 180°, +60°, −60° in the body frame (reference §1)."""
    assert [round(math.degrees(b)) for b in k.DRIVE_ANGLES] == [180, 60, -60]
    rims = k.rim_speeds_from_body(1.0, 0.0, 0.0, 0.08)
    assert math.isclose(rims[0], -1.0) and math.isclose(rims[1], 0.5) and math.isclose(rims[2], 0.5)


@given(angles, st.floats(-1, 1), st.floats(-1, 1), st.floats(-3, 3))
def test_eq7_then_eq2_round_trip(theta, vx, vy, w):
    l, r = 0.08, 0.025
    phidot = k.wheel_speeds_from_world(theta, l, r, (vx, vy, w))
    back = k.world_velocity_from_rims(theta, l, tuple(r * p for p in phidot))
    for got, want in zip(back, (vx, vy, w)):
        assert math.isclose(got, want, abs_tol=1e-9)


def test_plant_motion_obeys_eq2_for_a_steady_wheel_triple():
    """Run to steady state with an arbitrary duty triple; Eq. 2 of the measured wheel speeds
    gives the plant's world velocity, and Eq. 7 of that velocity gives the wheel speeds."""
    p = Plant.from_scenario(base_section(), seed=3)
    p.set_pose(0.3, -0.2, 0.9)
    for i, d in enumerate((0.4, -0.7, 0.2)):
        p.set_duty_signed(i, d)
    p.advance_to(4_000_000_000)
    theta = p.pose()[2]
    r, l = p.params.wheel.radius, p.params.body.wheel_distance
    rims = tuple(r * w for w in p.wheel_speeds())
    eq2 = k.world_velocity_from_rims(theta, l, rims)
    for got, want in zip(eq2, p.world_velocity()):
        assert math.isclose(got, want, rel_tol=1e-9, abs_tol=1e-12)
    eq7 = k.wheel_speeds_from_world(theta, l, r, p.world_velocity())
    for got, want in zip(eq7, p.wheel_speeds()):
        assert math.isclose(got, want, rel_tol=1e-9, abs_tol=1e-9)
    # and the pose moved as the integral of that velocity over the last 10 ms
    x0, y0, th0 = p.pose()
    vx, vy, w = p.world_velocity()
    p.advance_to(p.t_ns + 10_000_000)
    x1, y1, th1 = p.pose()
    assert math.isclose(th1 - th0, w * 0.01, rel_tol=1e-3)
    assert math.hypot(x1 - x0 - vx * 0.01, y1 - y0 - vy * 0.01) < 1e-3 * math.hypot(vx, vy) * 0.01 + 1e-4


def test_positive_direction_drives_positive_phidot():
    section = with_values(base_section(), floor__coulomb=0.0, floor__coulomb_rot=0.0)
    for i in range(3):
        p = Plant.from_scenario(section)
        p.set_bridge(i, 0.5, +1)
        p.advance_to(200_000_000)
        assert p.wheel_speeds()[i] > 0
        p.set_bridge(i, 0.5, -1)
        p.advance_to(1_000_000_000)
        assert p.wheel_speeds()[i] < 0
