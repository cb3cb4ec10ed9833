"""Drives against the datasheet and closed-form solutions (reference §2, §6, §7)."""

import dataclasses
import math

import pytest

from plant.model import Plant
from plant.motor import Drive
from plant.params import base_section, read, with_values

DATASHEET_TAU_M_S = 24.3e-3      # ref §2, A-max 19 6 V: τm = 24.3 ms
DATASHEET_N0_RPM = 9970.0        # ref §2: n0 ≈ 9 970 rpm at 6 V


def rk4(f, x, h):
    k1 = f(x)
    k2 = f(x + 0.5 * h * k1)
    k3 = f(x + 0.5 * h * k2)
    k4 = f(x + h * k3)
    return x + h * (k1 + 2 * k2 + 2 * k3 + k4) / 6.0


def test_free_motor_step_matches_datasheet_tau_and_no_load_speed():
    """Motor alone on its rotor inertia at 6 V, no bridge or gear: ω(t) rises with τm, to n0."""
    p = read(base_section())
    drive = dataclasses.replace(Drive.from_params(p), ratio=1.0, efficiency=1.0, r_on=0.0,
                                wheel_viscous=0.0, v_bat=p.motor.nominal_voltage, eps_wheel=1e-3)
    j = p.motor.rotor_inertia
    f = lambda w: drive.torque(drive.current(1.0, w), w) / j
    h, t, w, t63 = 1e-5, 0.0, 0.0, None
    w_final = None
    samples = []
    while t < 0.25:
        w = rk4(f, w, h)
        t += h
        samples.append((t, w))
    w_final = samples[-1][1]
    t63 = next(ts for ts, ws in samples if ws >= (1 - math.exp(-1)) * w_final)
    assert math.isclose(t63, DATASHEET_TAU_M_S, rel_tol=0.02)
    assert math.isclose(w_final * 60 / (2 * math.pi), DATASHEET_N0_RPM, rel_tol=0.02)


def closed_form_rotation(section, command):
    """Pure rotation: J_t ω̇ = 3(l/R) τ_w − B_ω ω − C_ω, all from the raw parameters."""
    p = read(section)
    m, g, w, b, br, fl = p.motor, p.gearhead, p.wheel, p.body, p.bridge, p.floor
    r, l, n = w.radius, b.wheel_distance, g.ratio
    j_eq = n * n * (m.rotor_inertia + g.inertia) + w.inertia
    j_t = b.yaw_inertia + 3 * l * l * j_eq / r ** 2
    r_loop = m.resistance + 2 * br.on_resistance
    # τ_w = η N kt ((s d V − kt N φ̇)/R_loop − I0) − b_w φ̇ , φ̇ = l ω / R
    drive0 = g.efficiency * n * m.torque_constant * (command * p.battery.voltage / r_loop - m.no_load_current)
    c_w = g.efficiency * n * n * m.torque_constant ** 2 / r_loop + w.viscous
    torque0 = 3 * (l / r) * drive0 - fl.coulomb_rot
    damping = 3 * (l / r) ** 2 * c_w + fl.viscous_rot
    return torque0 / damping, j_t / damping


def test_rotation_step_time_constant_and_steady_state():
    section = base_section()
    omega_ss, tau = closed_form_rotation(section, 0.8)
    plant = Plant.from_scenario(section)
    for i in range(3):
        plant.set_duty_signed(i, 0.8)
    plant.advance_to(int(round(tau * 1e9)))
    assert math.isclose(plant.body_velocity()[2], (1 - math.exp(-1)) * omega_ss, rel_tol=0.02)
    plant.advance_to(int(12 * tau * 1e9))
    assert math.isclose(plant.body_velocity()[2], omega_ss, rel_tol=0.02)


def test_translation_steady_state_matches_force_balance():
    """Duties (0, d, −d) drive along body +y: 2 sin60° τ_w/R = B v + C at steady state
    (in an open floor: 6 s at 0.93 m/s would meet the base arena's wall)."""
    section = with_values(base_section(), arena__walls=[])
    p = read(section)
    m, g, w, fl = p.motor, p.gearhead, p.wheel, p.floor
    r, n, r_loop = w.radius, g.ratio, m.resistance + 2 * p.bridge.on_resistance
    d = 0.6
    s60 = math.sin(math.pi / 3)
    # wheel speed φ̇ = s60 v / R; τ_w = a − c φ̇
    a = g.efficiency * n * m.torque_constant * (d * p.battery.voltage / r_loop - m.no_load_current)
    c = g.efficiency * n * n * m.torque_constant ** 2 / r_loop + w.viscous
    v_ss = (2 * s60 * a / r - fl.coulomb) / (2 * s60 * c * s60 / r ** 2 + fl.viscous)
    plant = Plant.from_scenario(section)
    plant.set_duty_signed(1, d)
    plant.set_duty_signed(2, -d)
    plant.advance_to(6_000_000_000)
    u, v, omega = plant.body_velocity()
    assert math.isclose(v, v_ss, rel_tol=0.005)
    assert abs(u) < 1e-9 and abs(omega) < 1e-9
    x, y, _ = plant.pose()
    assert abs(x) < 1e-9 and y > 0


def test_current_limit_of_the_bridge():
    """A-max 22-like winding (1.38 Ω) at stall would draw 7.2/1.78 = 4 A; the bridge caps 3 A."""
    section = with_values(base_section(), motor__resistance=1.38)
    plant = Plant.from_scenario(section)
    plant.set_duty_signed(0, 1.0)
    assert plant.motor_currents()[0] == pytest.approx(3.0)
    plant.set_duty_signed(0, -1.0)
    assert plant.motor_currents()[0] == pytest.approx(-3.0)


def test_brake_shorts_the_motor_and_stops_the_robot():
    plant = Plant.from_scenario(base_section())
    for i in range(3):
        plant.set_duty_signed(i, 1.0)
    plant.advance_to(1_000_000_000)
    w = plant.wheel_speeds()[0]
    assert w > 20
    for i in range(3):
        plant.set_bridge(i, 1.0, +1, brake=True)
    p = read(base_section())
    # braking current i = −ke N φ̇ / (R_a + 2 R_on), opposite to the motion
    expected = -p.motor.torque_constant * p.gearhead.ratio * w / (p.motor.resistance + 2 * p.bridge.on_resistance)
    assert plant.motor_currents()[0] == pytest.approx(expected)
    assert plant.motor_voltages()[0] == pytest.approx(-2 * p.bridge.on_resistance * expected)
    plant.advance_to(3_000_000_000)
    assert abs(plant.body_velocity()[2]) < 1e-3


def test_no_load_saturation_emerges_near_55_radps():
    """Ref §2: ω_wheel,0 ≈ 55 rad/s at 6 V; at 7.2 V, duty 1 and no floor: (V − R I0)/ke/N."""
    section = with_values(base_section(), floor__viscous=0.0, floor__coulomb=0.0,
                          floor__viscous_rot=0.0, floor__coulomb_rot=0.0, wheel__viscous=0.0)
    p = read(section)
    plant = Plant.from_scenario(section)
    for i in range(3):
        plant.set_duty_signed(i, 1.0)
    plant.advance_to(3_000_000_000)
    # no output torque ⇒ i = I0 whatever η: ω_m = (V − (R_a + 2R_on) I0)/ke
    expected = (p.battery.voltage - (p.motor.resistance + 2 * p.bridge.on_resistance) * p.motor.no_load_current
                ) / p.motor.torque_constant / p.gearhead.ratio
    assert plant.wheel_speeds()[0] == pytest.approx(expected, rel=0.005)
    assert 55 < expected < 70


def test_fast_rim_forces_agree_with_the_reference_equations():
    from hypothesis import given, settings, strategies as st
    drive = Drive.from_params(read(with_values(base_section(), motor__resistance=1.0)))
    r = 0.025

    @settings(max_examples=300, deadline=None)
    @given(st.tuples(*[st.floats(-1, 1)] * 3), st.tuples(*[st.floats(-3, 3)] * 3))
    def check(commands, rims):
        fast = drive.rim_forces(commands, rims, r)
        for c, rim, f in zip(commands, rims, fast):
            slow = drive.torque(drive.current(c, rim / r), rim / r) / r
            assert f == pytest.approx(slow, rel=1e-12, abs=1e-12)
    check()
