"""Rigid body, energy, encoders, time stepping and determinism of the Plant facade."""

import math

import pytest
from hypothesis import given, settings, strategies as st

from plant import encoder
from plant.model import Plant
from plant.params import base_section, read, with_values


def run(duties, t_ns, section=None, seed=0):
    plant = Plant.from_scenario(section or base_section(), seed=seed)
    for i, d in enumerate(duties):
        plant.set_duty_signed(i, d)
    plant.advance_to(t_ns)
    return plant


def test_equal_duties_give_pure_rotation():
    plant = run((0.5, 0.5, 0.5), 3_000_000_000)
    x, y, theta = plant.pose()
    u, v, w = plant.body_velocity()
    assert abs(x) < 1e-9 and abs(y) < 1e-9
    assert abs(u) < 1e-9 and abs(v) < 1e-9
    assert w > 1.0 and theta > 1.0                      # positive φ̇ on all wheels ⇒ CCW (Eq. 2 row 3)
    l, r = plant.params.body.wheel_distance, plant.params.wheel.radius
    for phi in plant.wheel_angles():                     # φ = l θ / R for pure rotation
        assert phi == pytest.approx(l * theta / r, rel=1e-9)


def test_power_balance_at_steady_state():
    """Battery power = copper + motor friction + gear loss + wheel viscous + floor (ref §7)."""
    duties = (0.3, 0.8, -0.4)
    plant = run(duties, 8_000_000_000)
    p = read(base_section())
    m, g, fl = p.motor, p.gearhead, p.floor
    currents = plant.motor_currents()
    speeds = plant.wheel_speeds()
    u, v, w = plant.body_velocity()
    eps = fl.stiction_speed
    assert min(abs(u), abs(v), abs(w * p.body.wheel_distance)) > eps   # outside the regularised zone
    p_in = sum(d * p.battery.voltage * i for d, i in zip(duties, currents))
    copper = sum((m.resistance + 2 * p.bridge.on_resistance) * i * i for i in currents)
    friction = sum(m.torque_constant * m.no_load_current * abs(g.ratio * s) for s in speeds)
    shafts = [(m.torque_constant * i - m.torque_constant * m.no_load_current * math.copysign(1, s)) * g.ratio * s
              for i, s in zip(currents, speeds)]
    # the gear loses (1 − η) of the power through it: motor → wheel, or wheel → motor
    gear = sum((1 - g.efficiency) * p_m if p_m >= 0 else -p_m * (1 / g.efficiency - 1) for p_m in shafts)
    wheel = sum(p.wheel.viscous * s * s for s in speeds)
    floor = (fl.viscous * (u * u + v * v) + fl.coulomb * (abs(u) + abs(v))
             + fl.viscous_rot * w * w + fl.coulomb_rot * abs(w))
    losses = copper + friction + gear + wheel + floor
    assert p_in > 1.0
    assert losses == pytest.approx(p_in, rel=1e-3)


def test_coasting_robot_conserves_energy_without_friction_terms():
    """With the drives disconnected (kt → tiny) and no floor, M_t|v|²/2 + J_t ω²/2 stays."""
    section = with_values(base_section(), motor__torque_constant=1e-9, motor__no_load_current=0.0,
                          wheel__viscous=0.0, floor__viscous=0.0, floor__coulomb=0.0,
                          floor__viscous_rot=0.0, floor__coulomb_rot=0.0)
    plant = Plant.from_scenario(section)
    b = plant.body
    b.u, b.v, b.omega = 0.4, -0.2, 1.5
    energy = lambda: 0.5 * b.m_t * (b.u ** 2 + b.v ** 2) + 0.5 * b.j_t * b.omega ** 2
    e0 = energy()
    plant.advance_to(5_000_000_000)
    assert energy() == pytest.approx(e0, rel=1e-3)
    assert math.hypot(b.u, b.v) > 0.1


def test_encoder_counts_follow_the_integrated_wheel_angle():
    plant = run((0.7, -0.3, 0.1), 0)
    dt_ns = 1_000_000
    integral = [0.0, 0.0, 0.0]
    prev = plant.wheel_speeds()
    for k in range(1, 2001):
        plant.advance_to(k * dt_ns)
        now = plant.wheel_speeds()
        for i in range(3):
            integral[i] += 0.5 * (prev[i] + now[i]) * dt_ns * 1e-9
        prev = now
    counts = plant.encoder_counts()
    assert plant.counts_per_turn == 1216
    for c, phi_int, phi in zip(counts, integral, plant.wheel_angles()):
        assert c == math.floor(phi * 1216 / (2 * math.pi))
        assert phi == pytest.approx(phi_int, rel=1e-3, abs=1e-3)
        assert abs(c - phi_int * 1216 / (2 * math.pi)) < 3


def test_one_wheel_turn_is_1216_counts():
    """Pure rotation until wheel 1 has turned exactly once: θ = 2πR/l."""
    plant = run((0.3, 0.3, 0.3), 0)
    r, l = plant.params.wheel.radius, plant.params.body.wheel_distance
    while plant.pose()[2] < 2 * math.pi * r / l:
        plant.advance_to(plant.t_ns + 100_000)
    assert plant.encoder_counts() == (1216, 1216, 1216)


def test_encoder_helpers():
    assert encoder.counts_per_wheel_turn(16, 4, 19) == 1216


def test_same_seed_same_run_and_window_independence():
    def session(windows_ns, seed):
        plant = Plant.from_scenario(base_section(), seed=seed)
        out = []
        t = 0
        for k, win in enumerate(windows_ns):
            plant.set_duty_signed(k % 3, ((k * 37) % 21 - 10) / 10)
            t += win
            plant.advance_to(t)
            out.append((plant.state_dict(), plant.gp2d02_latch(k % 8, t), plant.cmps03_registers(),
                        plant.accelerometer_volts()))
        return out

    aligned = [1_000_000 * (1 + k % 7) for k in range(300)]
    a, b = session(aligned, 7), session(aligned, 7)
    assert a == b
    c = session(aligned, 8)
    assert [s[0]["x_m"] for s in a] == [s[0]["x_m"] for s in c]       # ground truth has no noise
    assert [s[3] for s in a] != [s[3] for s in c]                      # sensor noise differs
    # windows off the step grid: one partial step per edge, the same physics to 1e-6
    odd = [w + (333_333 if k % 2 else -333_333) for k, w in enumerate(aligned)]
    d = session(odd, 7)
    assert d[-1][0]["t_ns"] == a[-1][0]["t_ns"]
    assert d[-1][0]["theta_rad"] == pytest.approx(a[-1][0]["theta_rad"], abs=2e-3)


def test_advance_refuses_time_going_backwards():
    plant = Plant.from_scenario(base_section())
    plant.advance_to(5_000_000)
    with pytest.raises(ValueError):
        plant.advance_to(4_000_000)
    with pytest.raises(TypeError):
        plant.advance_to(6e6)
    plant.advance_to(5_000_000)
    assert plant.t_ns == 5_000_000


@pytest.mark.parametrize("bad", [1.5, -0.1, float("nan"), "x"])
def test_set_bridge_refuses_bad_duty(bad):
    plant = Plant.from_scenario(base_section())
    with pytest.raises(ValueError):
        plant.set_bridge(0, bad, 1)
    with pytest.raises(ValueError):
        plant.set_duty_signed(0, bad if bad != -0.1 else -1.1)
    with pytest.raises(ValueError):
        plant.set_bridge(3, 0.5, 1)
    with pytest.raises(ValueError):
        plant.set_bridge(0, 0.5, 0)


def test_state_dict_is_plain_numbers():
    plant = run((0.2, 0.4, -0.1), 100_000_000)
    state = plant.state_dict()
    for key in ("x_m", "y_m", "theta_rad", "u_mps", "v_mps", "omega_radps", "wheel1_radps",
                "motor1_a", "encoder1_count", "cmps03_bearing_decideg", "gp2d02_7_count", "t_ns"):
        assert key in state
    assert all(type(v) in (int, float) for v in state.values())


def manoeuvre(step_ns, reversals, **values):
    """Five duty triples, 0.2 s each, repeated for 6 s; with or without wheel reversals."""
    plant = Plant.from_scenario(with_values(base_section(), step_ns=step_ns, **values))
    rough = [(0.6, -0.3, 0.2), (-0.8, 0.5, 0.5), (0, 0, 0), (0.3, 0.3, 0.3), (1, -1, 0)]
    smooth = [(0.6, -0.3, 0.2), (0.8, -0.5, 0.5), (0.4, -0.6, 0.1), (0.7, -0.2, 0.3), (1, -1, 0.05)]
    for k in range(30):
        for i, d in enumerate((rough if reversals else smooth)[k % 5]):
            plant.set_duty_signed(i, d)
        plant.advance_to((k + 1) * 200_000_000)
    return plant.pose()


def test_step_is_second_order_on_smooth_physics():
    """Without Coulomb terms and with η = 1 the model is smooth: ETD2RK errors fall 4× per halving."""
    smooth = dict(floor__coulomb=0.0, floor__coulomb_rot=0.0, gearhead__efficiency=1.0,
                  motor__no_load_current=0.0)
    ref = manoeuvre(100_000, False, **smooth)
    errors = [math.hypot(*(a - b for a, b in zip(manoeuvre(h, False, **smooth)[:2], ref[:2])))
              for h in (2_000_000, 1_000_000)]
    assert errors[1] < 1e-6
    assert errors[0] / errors[1] > 3.5


@pytest.mark.slow                  # 6 s at 50 us, twice: 240 000 reference steps, 3-10 s
def test_1ms_step_against_a_50us_reference():
    """With every default term (Coulomb zones, gear direction: non-smooth, first order)
    the 1 ms step stays within 3 mm and 10 mrad over 6 s of hard duty changes."""
    for reversals in (False, True):
        ref = manoeuvre(50_000, reversals)
        got = manoeuvre(1_000_000, reversals)
        assert math.hypot(got[0] - ref[0], got[1] - ref[1]) < 3e-3
        assert abs(got[2] - ref[2]) < 1e-2


@settings(max_examples=25, deadline=None)
@given(st.lists(st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1),
                          st.booleans(), st.integers(1, 40_000_000)), min_size=1, max_size=12))
def test_any_input_sequence_stays_physical(commands):
    """Random duties, brakes and window lengths: finite state, wheel speeds of the order
    of the no-load speed at full battery voltage (at most 0.88 of it in the steady states
    of all 27 full/zero duty sign patterns; 1.5 allows transients and back-driving),
    currents within the bridge limit."""
    plant = Plant.from_scenario(base_section())
    p = plant.params
    w_max = p.battery.voltage / p.motor.torque_constant / p.gearhead.ratio
    t = 0
    for d1, d2, d3, brake, window in commands:
        for i, d in enumerate((d1, d2, d3)):
            plant.set_bridge(i, abs(d), 1 if d >= 0 else -1, brake=brake and i == 0)
        t += window
        plant.advance_to(t)
        state = plant.state_dict()
        assert all(math.isfinite(v) for v in state.values())
        assert all(abs(w) <= 1.5 * w_max for w in plant.wheel_speeds())
        assert all(abs(i) <= p.bridge.current_limit + 1e-12 for i in plant.motor_currents())
