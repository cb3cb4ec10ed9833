"""The plant facade: the AxeBot's body, drives and sensors behind one object.

The plant process (Zenoh participant) and the PSoC peripherals talk to this class
only. Time is integer nanoseconds; inputs (H-bridge DIR/PWM/BRAKE) hold between
calls to :meth:`Plant.advance_to`. Steps are aligned to multiples of ``step_ns`` so
a run does not depend on how its windows are cut (a window edge off the grid gives
one partial step). Same parameters, seed and call sequence ⇒ same results.
"""

from __future__ import annotations

import math
from typing import Any

from network.errors import ConfigError
from plant import kinematics
from plant.arena import Arena
from plant.body import RigidBody, reflected_inertia, translational_mass, yaw_inertia_total
from plant.contact import resolve_wall_contacts
from plant.encoder import count_of, counts_per_wheel_turn
from plant.motor import Drive
from plant.noise import streams
from plant.params import PlantParams, read
from plant.sensors.accelerometer import Accelerometer, sensed_acceleration
from plant.sensors.cmps03 import Compass
from plant.sensors.gp2d02 import Gp2d02Bank

WHEELS = 3
_COS, _SIN = kinematics.DRIVE_COS, kinematics.DRIVE_SIN

# h·k_max allowed for the explicitly integrated part N of the step (docs/plant.md)
STABILITY_LIMIT = 1.0


def check_forward(now_ns: int, t_ns: int) -> None:
    """An advance_to target: an int of nanoseconds, not before now."""
    if not isinstance(t_ns, int):
        raise TypeError(f"t_ns must be an int of nanoseconds, got {type(t_ns).__name__}")
    if t_ns < now_ns:
        raise ValueError(f"advance_to({t_ns}): time runs forward only (now {now_ns})")


def _number(value: float, name: str, lo: float, hi: float) -> float:
    """A finite float in [lo, hi] or ValueError (inputs from the peripherals)."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} {value!r}: must be a number in {lo:g}..{hi:g}") from None
    if not lo <= x <= hi:                      # also refuses NaN
        raise ValueError(f"{name} {value!r}: must be a number in {lo:g}..{hi:g}")
    return x


class Plant:
    """Ground truth of the robot; see docs/plant.md for the equations and the step."""

    @classmethod
    def from_scenario(cls, section: dict[str, Any], seed: int = 0) -> "Plant":
        """Build from ``scenario["plant"]``; a bad key or value raises ConfigError."""
        return cls(read(section), seed)

    def __init__(self, params: PlantParams, seed: int = 0):
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ValueError(f"seed {seed!r}: must be a non-negative integer")
        self.params = params
        self.step_ns = params.step_ns
        self.t_ns = 0
        self.seed = seed
        self.drive = Drive.from_params(params)
        self.radius = params.wheel.radius
        self.l = params.body.wheel_distance
        self.body = self._make_body(params)
        self.counts_per_turn = counts_per_wheel_turn(
            params.encoder.counts_per_turn, params.encoder.decoding, params.gearhead.ratio)
        self._commands = [0.0, 0.0, 0.0]       # signed duty s·d after BRAKE
        self._bridge = [(0.0, 1, False)] * WHEELS
        self._phi = [0.0, 0.0, 0.0]            # wheel angles, rad
        self._floor = params.floor
        rng_gp, rng_cmps, rng_acc = streams(seed, 3)
        self.arena = Arena(params.arena.walls)
        self.scene = self.arena                # what the rangers see; a world adds the other robots
        self.wall_contacts = 0                 # contact resolutions so far (plant/contact.py)
        self.gp2d02 = Gp2d02Bank(params.gp2d02, params.body.rim_radius, rng_gp)
        self.compass = Compass(params.cmps03, rng_cmps)
        self.accel = Accelerometer(params.accelerometer, rng_acc)
        self._mount = (params.accelerometer.position_x, params.accelerometer.position_y)
        self.compass.measure(0, 0.0)
        self._check_step()

    # ---- construction -------------------------------------------------------------

    def _make_body(self, p: PlantParams) -> RigidBody:
        r, l = self.radius, self.l
        j_eq = reflected_inertia(p.gearhead.ratio, p.motor.rotor_inertia, p.gearhead.inertia, p.wheel.inertia)
        m_t = translational_mass(p.body.mass, j_eq, r)
        j_t = yaw_inertia_total(p.body.yaw_inertia, j_eq, r, l)
        c_w = self.drive.damping
        a_trans = (1.5 * c_w / (r * r) + p.floor.viscous) / m_t
        a_rot = (3.0 * l * l * c_w / (r * r) + p.floor.viscous_rot) / j_t
        self.j_eq = j_eq
        return RigidBody(p.body.mass, m_t, j_t, a_trans, a_rot)

    def stiffness(self) -> float:
        """Fastest rate (1/s) of the terms N integrates explicitly: the regularised Coulomb
        slopes of motors and floor, plus (bound) the back-EMF slope that a current-limited
        or back-driven wheel changes."""
        p, b, r, l = self.params, self.body, self.radius, self.l
        eps = p.floor.stiction_speed
        motor = self.drive.efficiency * self.drive.ratio * self.drive.friction / (r * eps)  # N/(m/s) per wheel
        trans = (1.5 * (motor + self.drive.damping / (r * r)) + p.floor.coulomb / eps) / b.m_t
        rot = (3.0 * l * l * (motor + self.drive.damping / (r * r)) + p.floor.coulomb_rot * l / eps) / b.j_t
        return max(trans, rot)

    def _check_step(self) -> None:
        k = self.stiffness() * self.step_ns * 1e-9
        if k > STABILITY_LIMIT:
            raise ConfigError(
                f"plant.step_ns: {self.step_ns} ns is too long for plant.floor.stiction_speed "
                f"{self._floor.stiction_speed} m/s (h·k = {k:.2f} > {STABILITY_LIMIT}); "
                f"shorten the step or widen the stiction speed")

    # ---- inputs -------------------------------------------------------------------

    def set_pose(self, x: float, y: float, theta: float) -> None:
        """Place the robot (start pose of a scenario, or a test); velocities are kept."""
        for name, value in (("x", x), ("y", y), ("theta", theta)):
            if not (isinstance(value, (int, float)) and math.isfinite(value)):
                raise ValueError(f"pose {name}={value!r}: must be a finite number")
        b = self.body
        b.x, b.y, b.theta = float(x), float(y), float(theta)
        self.compass.measure(self.t_ns, b.theta)

    def set_bridge(self, i: int, duty: float, direction: int, brake: bool = False) -> None:
        """H-bridge i (0..2): PWM duty 0..1, DIR +1/−1 (+1 drives +φ̇ of Eq. 2), BRAKE."""
        if i not in range(WHEELS):
            raise ValueError(f"wheel index {i!r}: must be 0, 1 or 2")
        duty = _number(duty, "duty", 0.0, 1.0)
        if direction not in (1, -1):
            raise ValueError(f"direction {direction!r}: must be +1 or -1")
        self._bridge[i] = (duty, int(direction), bool(brake))
        self._commands[i] = 0.0 if brake else direction * duty

    def set_duty_signed(self, i: int, d: float) -> None:
        """Convenience: d in −1..1 → DIR = sign(d), PWM = |d|, no brake."""
        d = _number(d, "signed duty", -1.0, 1.0)
        self.set_bridge(i, abs(d), 1 if d >= 0 else -1)

    # ---- integration --------------------------------------------------------------

    def advance_to(self, t_ns: int) -> None:
        """Integrate from the current time to t_ns with the inputs held."""
        check_forward(self.t_ns, t_ns)
        while self.t_ns < t_ns:
            self.integrate_step(self.step_end(t_ns))
            self.finish_step()

    def step_end(self, t_ns: int) -> int:
        """Where the next step from now ends on the way to t_ns: the next multiple of
        step_ns, or t_ns itself when that comes first (a window edge off the grid)."""
        return min((self.t_ns // self.step_ns + 1) * self.step_ns, t_ns)

    def integrate_step(self, t_end_ns: int) -> None:
        """One step of the body, wheels and accelerometer to t_end_ns, contacts not yet
        resolved: a world of several robots resolves theirs between this and finish_step."""
        b = self.body
        h_ns = t_end_ns - self.t_ns
        u, v, w = b.u, b.v, b.omega
        su, sv, dth, f0 = b.step(h_ns, self._forces)
        du, dv, dw = (f0[0] + b.mass * w * v) / b.m_t, (f0[1] - b.mass * w * u) / b.m_t, f0[2] / b.j_t
        self.accel.update(h_ns, *sensed_acceleration(du, dv, dw, u, v, w, *self._mount))
        r, ldth, phi = self.radius, self.l * dth, self._phi
        phi[0] += (-su + ldth) / r
        phi[1] += (_COS[1] * su + _SIN[1] * sv + ldth) / r
        phi[2] += (_COS[2] * su + _SIN[2] * sv + ldth) / r
        self.t_ns = t_end_ns

    def finish_step(self) -> None:
        """End the step: the walls, last, so the body never ends inside one; then the compass."""
        arena = self.params.arena
        self.wall_contacts += resolve_wall_contacts(self.body, self.arena, self.params.body.rim_radius,
                                                    arena.restitution, arena.wall_friction, arena.rest_speed)
        if self.t_ns >= self.compass.next_update_ns:
            self.compass.measure(self.t_ns, self.body.theta)

    def _forces(self, u: float, v: float, w: float) -> tuple[float, float, float]:
        """Applied generalised forces (F_u, F_v in N, T in N m) at body velocities (u, v, ω):
        the three wheels' rim forces projected on the body axes, minus floor friction
        B·q + C·sat(q/ε) per body axis (sat written out: this is the hot path)."""
        l, fl = self.l, self._floor
        lw = l * w
        rims = (-u + lw, _COS[1] * u + _SIN[1] * v + lw, _COS[2] * u + _SIN[2] * v + lw)
        f1, f2, f3 = self.drive.rim_forces(self._commands, rims, self.radius)
        eps = fl.stiction_speed
        su, sv, sw = u / eps, v / eps, lw / eps
        su = 1.0 if su > 1.0 else (-1.0 if su < -1.0 else su)
        sv = 1.0 if sv > 1.0 else (-1.0 if sv < -1.0 else sv)
        sw = 1.0 if sw > 1.0 else (-1.0 if sw < -1.0 else sw)
        fu = -f1 + _COS[1] * f2 + _COS[2] * f3 - fl.viscous * u - fl.coulomb * su
        fv = _SIN[1] * f2 + _SIN[2] * f3 - fl.viscous * v - fl.coulomb * sv
        tw = l * (f1 + f2 + f3) - fl.viscous_rot * w - fl.coulomb_rot * sw
        return fu, fv, tw

    # ---- ground truth -------------------------------------------------------------

    def pose(self) -> tuple[float, float, float]:
        """(x m, y m, θ rad) in the world frame; θ continuous, not wrapped."""
        b = self.body
        return (b.x, b.y, b.theta)

    def body_velocity(self) -> tuple[float, float, float]:
        """(u m/s, v m/s, ω rad/s) in the body frame."""
        b = self.body
        return (b.u, b.v, b.omega)

    def world_velocity(self) -> tuple[float, float, float]:
        """(ẋ m/s, ẏ m/s, θ̇ rad/s) in the world frame."""
        b = self.body
        vx, vy = kinematics.body_to_world(b.theta, b.u, b.v)
        return (vx, vy, b.omega)

    def body_acceleration(self) -> tuple[float, float, float]:
        """(u̇, v̇, ω̇) now: time derivatives of the body-frame velocities."""
        b = self.body
        return b.accelerations(*self._forces(b.u, b.v, b.omega))

    def wheel_speeds(self) -> tuple[float, float, float]:
        """φ̇ of each wheel shaft (rad/s), sign as in Eq. 2."""
        b, r = self.body, self.radius
        rims = kinematics.rim_speeds_from_body(b.u, b.v, b.omega, self.l)
        return (rims[0] / r, rims[1] / r, rims[2] / r)

    def wheel_angles(self) -> tuple[float, float, float]:
        """φ of each wheel (rad), integrated from rest at the start."""
        return (self._phi[0], self._phi[1], self._phi[2])

    def motor_currents(self) -> tuple[float, float, float]:
        """Armature currents (A) now, from the bridge commands and the wheel speeds."""
        w = self.wheel_speeds()
        return tuple(self.drive.current(c, s) for c, s in zip(self._commands, w))  # type: ignore[return-value]

    def motor_voltages(self) -> tuple[float, float, float]:
        """Motor terminal voltages (V) now."""
        return tuple(self.drive.terminal_voltage(c, i)  # type: ignore[return-value]
                     for c, i in zip(self._commands, self.motor_currents()))

    def encoder_counts(self) -> tuple[int, int, int]:
        """Cumulative signed ×4 counts (1216 per wheel turn), not wrapped."""
        n = self.counts_per_turn
        return (count_of(self._phi[0], n), count_of(self._phi[1], n), count_of(self._phi[2], n))

    # ---- sensors ------------------------------------------------------------------

    def gp2d02_latch(self, i: int, t_ns: int) -> int:
        """Sensor i (0..7) starts a measurement at t (Vin low): latch and return its byte.

        The distance is ray cast into ``scene`` at the plant's current pose (advance to t first)."""
        if i not in range(len(self.gp2d02)):
            raise ValueError(f"GP2D02 index {i!r}: must be 0..{len(self.gp2d02) - 1}")
        return self.gp2d02.latch(i, t_ns, self.pose(), self.scene)

    def gp2d02_value(self, i: int) -> int:
        """The byte latched last by sensor i (shifted out MSB first by the 8 clocks)."""
        return self.gp2d02.latched[i]

    def gp2d02_values(self) -> tuple[int, ...]:
        """The bytes latched last by all eight sensors (one call for a sensor frame)."""
        return tuple(self.gp2d02.latched)

    def cmps03_registers(self) -> bytes:
        """The CMPS03's 16-byte register file as read over I2C now."""
        return self.compass.registers()

    def cmps03_write(self, register: int, value: int) -> None:
        """An I2C write to the CMPS03 (only register 15, calibrate, is writable)."""
        self.compass.write(register, value)

    def accelerometer_volts(self) -> tuple[float, float]:
        """(V_x, V_y) of the DE-ACCM5G outputs now."""
        return self.accel.volts()

    # ---- telemetry ----------------------------------------------------------------

    def state_dict(self) -> dict[str, float | int]:
        """Everything above as plain numbers, keys with units (for telemetry and status)."""
        x, y, th = self.pose()
        u, v, w = self.body_velocity()
        vx, vy, _ = self.world_velocity()
        out: dict[str, float | int] = {
            "t_ns": self.t_ns, "x_m": x, "y_m": y, "theta_rad": th,
            "u_mps": u, "v_mps": v, "omega_radps": w, "vx_mps": vx, "vy_mps": vy,
        }
        for k, (sp, cur, cnt, (duty, direction, brake)) in enumerate(zip(
                self.wheel_speeds(), self.motor_currents(), self.encoder_counts(), self._bridge), 1):
            out[f"wheel{k}_radps"] = sp
            out[f"motor{k}_a"] = cur
            out[f"encoder{k}_count"] = cnt
            out[f"bridge{k}_duty"] = duty
            out[f"bridge{k}_dir"] = direction
            out[f"bridge{k}_brake"] = int(brake)
        for k, value in enumerate(self.gp2d02.latched):
            out[f"gp2d02_{k}_count"] = value
        out["cmps03_bearing_decideg"] = self.compass.bearing_decideg
        out["accel_x_mps2"], out["accel_y_mps2"] = self.accel.ax, self.accel.ay
        out["wall_clearance_m"] = self.arena.clearance(x, y) - self.params.body.rim_radius
        out["wall_contacts"] = self.wall_contacts
        return out
