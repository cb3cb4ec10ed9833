"""Several robots in one arena (plant/world.py, plant/contact.py, plant/scene.py, the
plant participant; docs/plant.md "Several robots")."""

import copy
import csv
import math
import re

import pytest

from network.window import READ, READING, SIGNAL, Envelope
from plant import kinematics
from plant.body import RigidBody
from plant.contact import resolve_body_contacts
from plant.model import Plant
from plant.noise import robot_seed
from plant.params import base_section, read
from plant.participant import TRUTH_COLUMNS, PlantNode
from plant.world import World
from tests.conftest import MS

PARAMS = read(base_section())
R = PARAMS.body.rim_radius
ARENA = PARAMS.arena


def drive_along_body_x(plant, speed=1.0):
    """Duties that push the body along its own +x (rim speeds of Eq. 2 for u alone)."""
    rims = kinematics.rim_speeds_from_body(1.0, 0.0, 0.0, plant.params.body.wheel_distance)
    top = max(abs(r) for r in rims)
    for i, r in enumerate(rims):
        plant.set_duty_signed(i, speed * r / top)


def scenario(robots=1, start=None, seed=3):
    fleet = {"robots": robots} if start is None else {"robots": robots, "start": start}
    return {"plant": copy.deepcopy(base_section()), "run": {"seed": seed}, "fleet": fleet}


def snapshot(plant):
    return (plant.state_dict(), plant.cmps03_registers(), plant.accelerometer_volts(), plant.wheel_angles())


# ---- one robot: the world is a lone plant ----------------------------------------------

def test_a_world_of_one_robot_is_a_lone_plant_bit_for_bit():
    start = (2.8, 3.3, 0.3)                             # near a corner: the walls take part
    lone = Plant(PARAMS, seed=7)
    lone.set_pose(*start)
    world = World(PARAMS, [start], seed=7)
    robot = world.robot(1)
    t = 0
    for k in range(30):
        for plant in (lone, robot):
            for i in range(3):
                plant.set_duty_signed(i, max(-1.0, min(1.0, 0.3 * (i - 1) + math.sin(0.2 * k + 2.1 * i))))
        t += 137 * MS + 12_345 * k                      # window edges off the step grid
        lone.advance_to(t)
        world.advance_to(t)
        assert lone.gp2d02_latch(k % 8, t) == world.gp2d02_latch(1, k % 8, t)
        assert snapshot(lone) == snapshot(robot)
    assert robot.wall_contacts > 0 and world.robot_contacts == [0]


def test_robot_one_keeps_the_run_seed_and_the_others_get_their_own():
    seeds = [robot_seed(5, k) for k in range(1, 9)]
    assert seeds[0] == 5 and len(set(seeds)) == 8
    assert seeds == [robot_seed(5, k) for k in range(1, 9)]


def test_the_same_seed_and_inputs_give_the_same_world_and_another_seed_another():
    def run(seed):
        world = World.from_scenario(scenario(3, [[-1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, math.pi]]), seed=seed)
        for k, plant in enumerate(world.robots):
            drive_along_body_x(plant, 0.5 + 0.2 * k)
        for t in range(50, 2001, 50):
            world.advance_to(t * MS)
            for k in (1, 2, 3):
                world.gp2d02_latch(k, t % 8, t * MS)
        return [snapshot(p) for p in world.robots], world.robot_contacts
    first = run(9)
    assert run(9) == first
    # the control: the seed reaches the world (its sensor and motor noise), so equal runs mean something
    other = run(10)
    assert all(a != b for a, b in zip(other[0], first[0]))        # every robot's own noise moved


def test_the_world_places_every_robot_at_its_start_pose():
    start = [[-1.5, 0.5, 0.0], [1.5, 0.5, 3.0]]
    world = World.from_scenario(scenario(2, start), seed=1)
    assert [list(p.pose()) for p in world.robots] == start
    with pytest.raises(ValueError):
        world.robot(3)


# ---- robot–robot contact ---------------------------------------------------------------

def bodies_touching(gap, vel_a, vel_b, omega_a=0.0, omega_b=0.0, angle=0.0):
    """Two bodies of the base robot, b at ``angle`` from a, their rims overlapping by −gap."""
    template = Plant(PARAMS).body
    out = []
    for d, (vx, vy), w, theta in ((0.0, vel_a, omega_a, 0.0), (2 * R + gap, vel_b, omega_b, 0.4)):
        b = RigidBody(template.mass, template.m_t, template.j_t, template.a_trans, template.a_rot)
        b.x, b.y, b.theta = d * math.cos(angle), d * math.sin(angle), theta
        c, s = math.cos(theta), math.sin(theta)
        b.u, b.v, b.omega = c * vx + s * vy, -s * vx + c * vy, w      # world velocity into the body frame
        out.append(b)
    return out


def world_velocity(b):
    return kinematics.body_to_world(b.theta, b.u, b.v)


def momentum(bodies):
    """Linear momentum and angular momentum about the origin, with the bodies' M_t and J_t."""
    px = sum(b.m_t * world_velocity(b)[0] for b in bodies)
    py = sum(b.m_t * world_velocity(b)[1] for b in bodies)
    lz = sum(b.m_t * (b.x * world_velocity(b)[1] - b.y * world_velocity(b)[0]) + b.j_t * b.omega for b in bodies)
    return px, py, lz


def kinetic_energy(bodies):
    return sum(0.5 * b.m_t * (b.u ** 2 + b.v ** 2) + 0.5 * b.j_t * b.omega ** 2 for b in bodies)


def test_a_head_on_impact_reverses_the_closing_speed_by_the_restitution():
    a, b = bodies_touching(-1e-3, (0.5, 0.0), (-0.5, 0.0))
    before = momentum([a, b])
    counts = resolve_body_contacts([a, b], R, ARENA.restitution, ARENA.wall_friction, ARENA.rest_speed)
    assert counts == [1, 1]
    assert world_velocity(a)[0] == pytest.approx(-ARENA.restitution * 0.5, abs=1e-12)
    assert world_velocity(b)[0] == pytest.approx(ARENA.restitution * 0.5, abs=1e-12)
    assert momentum([a, b]) == pytest.approx(before, abs=1e-12)
    assert math.hypot(b.x - a.x, b.y - a.y) == pytest.approx(2 * R, abs=1e-12)
    assert a.x == pytest.approx(-0.5e-3, abs=1e-12)                  # pushed apart half each


@pytest.mark.parametrize("mu", [0.0, 0.4, 2.0])
def test_an_oblique_spinning_impact_conserves_momentum_and_loses_energy(mu):
    a, b = bodies_touching(-2e-3, (0.6, 0.3), (-0.2, -0.4), omega_a=3.0, omega_b=-1.0, angle=0.3)
    energy = kinetic_energy([a, b])
    velocities = [(body.u, body.v, body.omega) for body in (a, b)]
    assert resolve_body_contacts([a, b], R, ARENA.restitution, mu, ARENA.rest_speed) == [1, 1]
    after = momentum([a, b])
    resolved = [(body.u, body.v, body.omega) for body in (a, b)]
    # the impulse pair acts at one point, so both momenta hold; compared at the pushed-out
    # centres, as the push-out itself moves the moment arms
    for body, (u, v, w) in zip((a, b), velocities):
        body.u, body.v, body.omega = u, v, w
    assert after == pytest.approx(momentum([a, b]), abs=1e-12)
    for body, (u, v, w) in zip((a, b), resolved):
        body.u, body.v, body.omega = u, v, w
    assert math.hypot(b.x - a.x, b.y - a.y) >= 2 * R - 1e-12
    assert kinetic_energy([a, b]) <= energy + 1e-12


def test_robots_driven_at_each_other_stop_and_never_overlap():
    world = World.from_scenario(scenario(2, [[-0.6, 0.0, 0.0], [0.6, 0.0, math.pi]]), seed=1)
    for plant in world.robots:
        drive_along_body_x(plant)
    closest = math.inf
    for t in range(1, 3001):
        world.advance_to(t * MS)
        (ax, ay, _), (bx, by, _) = world.robot(1).pose(), world.robot(2).pose()
        closest = min(closest, math.hypot(bx - ax, by - ay))
    assert closest >= 2 * R - 1e-9
    assert world.robot_contacts[0] == world.robot_contacts[1] > 0
    for plant in world.robots:
        assert abs(plant.world_velocity()[0]) < 1e-2            # pushing on each other, stalled
        assert plant.wall_contacts == 0
    assert world.robot(1).pose()[0] == pytest.approx(-world.robot(2).pose()[0], abs=1e-3)


def test_a_robot_pushed_into_a_wall_by_another_stays_in_the_room():
    world = World.from_scenario(scenario(2, [[2.3, 0.0, 0.0], [2.6, 0.0, 0.0]]), seed=1)
    for plant in world.robots:
        drive_along_body_x(plant)
    closest = math.inf
    for t in range(1, 2001):
        world.advance_to(t * MS)
        for plant in world.robots:
            assert plant.arena.clearance(*plant.pose()[:2]) >= R - 1e-9      # walls are resolved last
        (ax, ay, _), (bx, by, _) = world.robot(1).pose(), world.robot(2).pose()
        closest = min(closest, math.hypot(bx - ax, by - ay))
    assert closest >= 2 * R - 1e-3                          # pinned against the wall: at most a small overlap
    assert world.robot(2).wall_contacts > 0 and world.robot_contacts[0] > 0


# ---- rays see the other robots ---------------------------------------------------------

@pytest.mark.parametrize("offset_y", [0.0, 0.05])
def test_a_ranger_sees_the_robot_in_front_of_it(offset_y):
    centre_distance = 0.40
    world = World.from_scenario(scenario(2, [[0.0, 0.0, 0.0], [centre_distance, offset_y, 1.0]]), seed=1)
    world.gp2d02_latch(1, 0, 0)
    # sensor 0's face is at (R, 0), looking along +x; the other disc's near side is at
    # x = d − √(R² − y₀²)
    expected_m = centre_distance - math.sqrt(R * R - offset_y * offset_y) - R
    assert world.robot(1).gp2d02.distance_cm[0] == pytest.approx(100 * expected_m, abs=1e-9)
    world.gp2d02_latch(1, 4, 0)                             # looking away: the west wall, 3 m off
    assert world.robot(1).gp2d02.distance_cm[4] == pytest.approx(100 * (3.0 - R), abs=1e-9)


def test_a_ranger_misses_a_robot_beside_its_ray():
    world = World.from_scenario(scenario(2, [[0.0, 0.0, 0.0], [0.40, 2 * R, 0.0]]), seed=1)
    world.gp2d02_latch(1, 0, 0)
    assert world.robot(1).gp2d02.distance_cm[0] == pytest.approx(100 * (3.0 - R), abs=1e-9)


# ---- the participant ---------------------------------------------------------------------

def sig(t, *payload):
    return Envelope(t, SIGNAL, list(payload))


def bridge(t, k, wheel, duty):
    return sig(t, "bridge", [wheel, duty, 1, False], k)


def test_the_plant_answers_sample_requests_only(tmp_path):
    node = PlantNode(scenario(), tmp_path)
    step = node.advance(0, 20 * MS, [bridge(5 * MS, 1, 0, 0.5)])
    assert step.outbox == [] and step.reached_ns == 20 * MS
    step = node.advance(20 * MS, 40 * MS, [bridge(40 * MS, 1, 1, 0.5), sig(40 * MS, READ, None, 1)])
    [answer] = step.outbox
    assert answer.t_ns == 40 * MS and answer.kind == SIGNAL and answer.payload[0::2] == [READING, 1]
    assert answer.payload[1]["encoders"] == list(node.plant.encoder_counts())
    assert node.plant.t_ns == 40 * MS and node.plant.state_dict()["bridge2_duty"] == 0.5
    assert set(node.status()) == {"t_virtual_s", "ground_truth", "ignored_signals", "state"}
    node.close()
    rows = list(csv.reader((tmp_path / "ground_truth.csv").open()))
    assert tuple(rows[0]) == TRUTH_COLUMNS and [int(r[0]) for r in rows[1:]] == [0, 10 * MS, 20 * MS, 30 * MS, 40 * MS]
    assert not (tmp_path / "robot2").exists()


def test_a_fleet_plant_answers_each_robot_in_the_order_asked(tmp_path):
    node = PlantNode(scenario(3, [[-1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]), tmp_path)
    t = 30 * MS
    inbox = [bridge(MS, 2, 0, 0.8), sig(t, "gp2d02_start", "all", 3), sig(t, READ, None, 3),
             sig(t, READ, None, 1), sig(t, READ, None, 2)]
    step = node.advance(0, t, inbox)
    assert [env.payload[2] for env in step.outbox] == [3, 1, 2]
    assert all(env.t_ns == t and env.payload[0] == READING for env in step.outbox)
    assert [env.payload[1]["encoders"] for env in step.outbox] == \
        [list(node.world.robot(k).encoder_counts()) for k in (3, 1, 2)]
    assert step.outbox[0].payload[1]["gp2d02"] == list(node.world.robot(3).gp2d02_values())
    assert node.world.robot(3).gp2d02.latched_at_ns[0] == t and node.world.robot(1).gp2d02.latched_at_ns[0] == -1
    status = node.status()
    assert [r["robot"] for r in status["robots"]] == [1, 2, 3]
    assert status["ground_truth"] == status["robots"][0]["ground_truth"]
    assert status["robots"][1]["state"]["bridge1_duty"] == 0.8 and status["robots"][2]["robot_contacts"] == 0
    node.close()
    for k, path in ((1, tmp_path), (2, tmp_path / "robot2"), (3, tmp_path / "robot3")):
        rows = list(csv.reader((path / "ground_truth.csv").open()))
        assert tuple(rows[0]) == TRUTH_COLUMNS and len(rows) == 1 + 4
        assert float(rows[1][1]) == pytest.approx(float(k - 2), abs=1e-6)


def test_malformed_signals_are_counted_and_dropped():
    node = PlantNode(scenario(2), None)
    t = MS
    bad = [sig(t, "bridge", [0, 0.5, 1, False]),                 # no robot index
           sig(t, "bridge", [0, 0.5, 1, False], 0), sig(t, "bridge", [0, 0.5, 1, False], 3),
           sig(t, "bridge", [0, 0.5, 1, False], True), sig(t, "bridge", [0, 0.5, 1, False], "1"),
           sig(t, "warp", 1, 1), sig(t, READ, 0, 1), sig(t, "bridge", [7, 0.5, 1, False], 1),
           sig(t, "bridge", "fast", 2), sig(t, "cmps03_write", [3], 1), Envelope(t, "can", [1, 2, 3]),
           Envelope(t, SIGNAL, READ), Envelope(t, SIGNAL, None)]
    step = node.advance(0, 2 * MS, bad)
    assert step.outbox == [] and node.ignored_signals == len(bad) == node.malformed.total
    assert all(p.state_dict()["bridge1_duty"] == 0.0 for p in node.world.robots)


@pytest.mark.parametrize("poses, says", [
    ([(0.0, 0.5, 0.0), (0.1, 0.5, 0.0)], "robots 1 and 2 overlap at the start"),
    ([(0.0, 0.0, 0.0), (2.95, 0.5, 0.0)], "fleet.start[1]: robot 2 at (2.95, 0.5) m overlaps a wall"),
])
def test_a_start_with_robots_overlapping_each_other_or_a_wall_is_refused(poses, says):
    from network.errors import ConfigError
    with pytest.raises(ConfigError, match=re.escape(says)):
        World(read(base_section()), poses, seed=1)
