"""The arena's walls stop the body (plant/contact.py, docs/plant.md §8)."""

import math

import pytest
from hypothesis import given, settings, strategies as st

from plant import kinematics
from plant.arena import Arena
from plant.contact import resolve_wall_contacts
from plant.model import Plant
from plant.params import base_section, with_values
from tests.conftest import MS

WALL_X = 3.0                      # the east wall of the base arena (axebot/scenarios/base/plant.toml)


def drive(plant, heading_rad):
    """Full duty on the wheels towards a world direction (the body stays at θ = 0 here)."""
    rims = kinematics.rim_speeds_from_body(math.cos(heading_rad), math.sin(heading_rad), 0.0,
                                           plant.params.body.wheel_distance)
    top = max(abs(r) for r in rims)
    for i, r in enumerate(rims):
        plant.set_duty_signed(i, r / top)


def run_into_wall(plant, heading_rad, duration_ms, start=(2.6, 0.0, 0.0)):
    plant.set_pose(*start)
    drive(plant, heading_rad)
    clearances = []
    for k in range(1, duration_ms + 1):
        plant.advance_to(k * MS)
        clearances.append(plant.arena.clearance(*plant.pose()[:2]))
    return clearances


def test_driving_into_a_wall_stops_the_body_at_the_wall():
    plant = Plant.from_scenario(base_section())
    radius = plant.params.body.rim_radius
    clearances = run_into_wall(plant, 0.0, 3000)
    assert min(clearances) >= radius - 1e-9                      # never inside, let alone across
    x, y, _ = plant.pose()
    assert x == pytest.approx(WALL_X - radius, abs=1e-6)
    vx, vy, _ = plant.world_velocity()
    assert abs(vx) < 1e-3
    assert plant.wall_contacts > 0 and plant.state_dict()["wall_clearance_m"] == pytest.approx(0.0, abs=1e-6)
    assert max(abs(c) for c in plant.motor_currents()) > 1.0      # the stalled drives push on the wall


def test_an_oblique_push_slides_along_the_wall_and_friction_slows_the_slide():
    slides = {}
    for mu in (0.0, 0.8):
        section = with_values(base_section(), arena__wall_friction=mu)
        plant = Plant.from_scenario(section)
        run_into_wall(plant, math.radians(30), 1500)
        slides[mu] = plant.pose()[1]
        assert plant.pose()[0] <= WALL_X - plant.params.body.rim_radius + 1e-9
    assert slides[0.0] > slides[0.8] > 0.0


def test_gp2d02_rays_still_see_the_wall_the_robot_is_pressed_against():
    plant = Plant.from_scenario(base_section())
    run_into_wall(plant, 0.0, 2000)
    bank, pose = plant.gp2d02, plant.pose()
    facing, behind = bank.distance(0, pose, plant.arena), bank.distance(4, pose, plant.arena)
    assert facing == pytest.approx(0.0, abs=1e-3)                 # sensor 0 looks along +x, at the wall
    # the stalled drives' equal current limits turn the body a little against the wall
    assert behind == pytest.approx(100 * (2 * WALL_X - 2 * plant.params.body.rim_radius), rel=1e-2)
    assert abs(plant.gp2d02_latch(0, plant.t_ns) - plant.params.gp2d02.contact_value) <= 4   # noise_near = 1 count


def body_at_wall(u, v, omega, theta=0.0):
    plant = Plant.from_scenario(base_section())
    radius = plant.params.body.rim_radius
    b = plant.body
    b.x, b.y, b.theta = WALL_X - radius + 1e-4, 0.0, theta      # 0.1 mm into the east wall
    b.u, b.v, b.omega = u, v, omega
    return plant, b, radius


def test_an_impact_keeps_the_restitution_of_the_normal_speed():
    plant, b, radius = body_at_wall(1.0, 0.0, 0.0)
    arena = plant.params.arena
    assert resolve_wall_contacts(b, plant.arena, radius, arena.restitution, arena.wall_friction) == 1
    assert b.x == pytest.approx(WALL_X - radius)
    assert b.u == pytest.approx(-arena.restitution) and b.v == pytest.approx(0.0) and b.omega == 0.0
    plant, b, radius = body_at_wall(0.5 * arena.rest_speed, 0.0, 0.0)     # a resting push: no bounce
    resolve_wall_contacts(b, plant.arena, radius, arena.restitution, arena.wall_friction, arena.rest_speed)
    assert b.u == pytest.approx(0.0, abs=1e-15)


def test_friction_at_an_impact_is_bounded_by_mu_times_the_normal_impulse():
    plant, b, radius = body_at_wall(1.0, 2.0, 0.0)            # fast slide, slow approach
    e, mu = 0.3, 0.4
    resolve_wall_contacts(b, plant.arena, radius, e, mu)
    # the tangential speed loses at most mu (1 + e) |v_n|, and the body spins the way the rim rubs
    assert b.v == pytest.approx(2.0 - mu * (1 + e) * 1.0)
    assert b.omega < 0.0
    plant, b, radius = body_at_wall(1.0, 0.01, 0.0)           # slow slide: friction stops the slip exactly
    resolve_wall_contacts(b, plant.arena, radius, e, mu)
    assert b.v - b.omega * radius == pytest.approx(0.0, abs=1e-12) or \
        (b.v + b.omega * radius) == pytest.approx(0.0, abs=1e-12)


def test_a_separating_body_gets_no_impulse_and_a_corner_is_resolved():
    plant, b, radius = body_at_wall(-0.5, 0.3, 0.2)
    resolve_wall_contacts(b, plant.arena, radius, 0.3, 0.4)
    assert (b.u, b.v, b.omega) == (-0.5, 0.3, 0.2) and b.x == pytest.approx(WALL_X - radius)
    arena = Arena([[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]])
    plant.body.x, plant.body.y = 0.95, 0.95                   # deep in the north-east corner
    resolve_wall_contacts(plant.body, arena, radius, 0.3, 0.4)
    assert arena.clearance(plant.body.x, plant.body.y) >= radius - 1e-9


@settings(max_examples=25, deadline=None)
@given(heading=st.floats(-math.pi, math.pi), spin=st.floats(-1.0, 1.0),
       start_x=st.floats(-2.5, 2.5), start_y=st.floats(-2.0, 3.0))
def test_the_ground_truth_never_crosses_a_wall(heading, spin, start_x, start_y):
    plant = Plant.from_scenario(base_section())
    radius = plant.params.body.rim_radius
    plant.set_pose(start_x, start_y, 0.0)
    rims = kinematics.rim_speeds_from_body(math.cos(heading), math.sin(heading), spin,
                                           plant.params.body.wheel_distance)
    top = max(abs(r) for r in rims)
    for i, r in enumerate(rims):
        plant.set_duty_signed(i, r / top)
    for k in range(1, 41):
        plant.advance_to(k * 100 * MS)
        x, y, _ = plant.pose()
        assert -3.0 + radius - 1e-9 <= x <= 3.0 - radius + 1e-9 and -2.5 + radius - 1e-9 <= y <= 3.5 - radius + 1e-9
