"""The diffbot's physics: a differential-drive body on two DC gearmotors with encoders.

The body is the standard planar differential-drive model with the centre of mass on the
wheel axle, no wheel slip (Dhaouadi & Abu Hatab, "Dynamic Modelling of Differential-Drive
Mobile Robots using Lagrange and Newton-Euler Methodologies: A Unified Framework",
Adv. Robot. Autom. 2:107, 2013, eqs. for d = 0), with the wheels' and rotors' inertia
reflected onto it::

    (m + 2 J_w / r^2)       dv/dt = (tau_R + tau_L) / r
    (I + 2 J_w L^2 / r^2)   dw/dt = L (tau_R - tau_L) / r        L = track / 2

Each wheel is driven by a permanent-magnet DC gearmotor whose armature inductance is
neglected (its electrical time constant is far below the 1 ms step), so the current is
algebraic; at the gearbox output shaft::

    i = (V - k_e omega) / R,     tau = eta k_e i - b omega,    V = duty * supply

(k_e: back-EMF constant at the output shaft; eta: gearbox efficiency; b: viscous
friction). With the duties held, v and w are two decoupled first-order linear systems,
integrated exactly (exponential solution) over each step; the pose is advanced along the
arc of the step's mean speeds. Every instant is an integer number of nanoseconds.

The encoders count ``counts_per_rev`` quadrature edges per wheel revolution; a read gives
the integer count of each wheel's angle (floor).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from network.errors import ConfigError
from network.scenario import check_keys, require_number, section, value_of

WORLD_KEYS = ("step_ns", "wheel_radius", "track_width", "mass", "yaw_inertia", "wheel_inertia",
              "back_emf_constant", "resistance", "gear_efficiency", "viscous_friction", "supply_voltage",
              "encoder_counts_per_rev")
INTEGER_KEYS = ("step_ns", "encoder_counts_per_rev")


def diffbot_table(scenario: dict[str, Any], part: str, keys: tuple[str, ...]) -> dict[str, Any]:
    """``[diffbot.<part>]`` of the scenario, its keys checked against ``keys``."""
    top = section(scenario, "diffbot")
    check_keys(top, ("world", "board", "host"), "diffbot")
    table = top.get(part, {})
    if not isinstance(table, dict):
        raise ConfigError(f"[diffbot.{part}] must be a table")
    check_keys(table, keys, f"diffbot.{part}")
    return table


def numbers(table: dict[str, Any], where: str, keys: tuple[str, ...], integer: tuple[str, ...] = (),
            signed: tuple[str, ...] = (), positive: tuple[str, ...] = ()) -> dict[str, Any]:
    """Every key of ``keys`` as a number (bare or ``{value, unit, source}``), at least 0
    unless it is ``signed``, above 0 if ``positive``; none may be missing: the scenario
    gives every parameter."""
    out = {}
    for key in keys:
        if key not in table:
            raise ConfigError(f"{where}.{key}: missing (every diffbot parameter is given in the scenario)")
        out[key] = require_number(value_of(table[key], f"{where}.{key}"), f"{where}.{key}",
                                  minimum=None if key in signed else 0, integer=key in integer)
        if key in positive and not out[key] > 0:
            raise ConfigError(f"{where}.{key}: must be positive")
    return out


@dataclass(frozen=True)
class DiffDriveParams:
    step_ns: int
    wheel_radius: float
    track_width: float
    mass: float
    yaw_inertia: float
    wheel_inertia: float
    back_emf_constant: float
    resistance: float
    gear_efficiency: float
    viscous_friction: float
    supply_voltage: float
    encoder_counts_per_rev: int

    @classmethod
    def from_scenario(cls, scenario: dict[str, Any]) -> "DiffDriveParams":
        values = numbers(diffbot_table(scenario, "world", WORLD_KEYS), "diffbot.world", WORLD_KEYS, INTEGER_KEYS,
                         positive=("step_ns", "wheel_radius", "track_width", "mass", "yaw_inertia", "resistance",
                                   "encoder_counts_per_rev"))
        if values["gear_efficiency"] > 1:
            raise ConfigError("diffbot.world.gear_efficiency: at most 1")
        return cls(**values)


class FirstOrder:
    """dx/dt = -a x + g u, solved exactly over a step with u held."""

    def __init__(self, a: float, g: float) -> None:
        self.a, self.g = a, g

    def step(self, x0: float, u: float, h_s: float) -> tuple[float, float]:
        """(x at the step's end, the integral of x over the step)."""
        x_ss = self.g * u / self.a
        decay = math.exp(-self.a * h_s)
        return x_ss + (x0 - x_ss) * decay, x_ss * h_s + (x0 - x_ss) * (1.0 - decay) / self.a


class DiffDrive:
    """One robot: pose (x, y, theta unwrapped), body speeds (v, w), wheel angles, duties."""

    def __init__(self, p: DiffDriveParams, start: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:
        self.p = p
        r, half = p.wheel_radius, p.track_width / 2
        damping = p.gear_efficiency * p.back_emf_constant ** 2 / p.resistance + p.viscous_friction
        gain = p.gear_efficiency * p.back_emf_constant / p.resistance
        m_eff = p.mass + 2 * p.wheel_inertia / r ** 2
        i_eff = p.yaw_inertia + 2 * p.wheel_inertia * half ** 2 / r ** 2
        # u_v = V_R + V_L, u_w = V_R - V_L
        self.translation = FirstOrder(2 * damping / (r ** 2 * m_eff), gain / (r * m_eff))
        self.rotation = FirstOrder(2 * damping * half ** 2 / (r ** 2 * i_eff), gain * half / (r * i_eff))
        self.t_ns = 0
        self.x, self.y, self.theta = (float(c) for c in start)
        self.v = self.w = 0.0
        self.phi = [0.0, 0.0]             # left, right wheel angles (rad)
        self.duty = [0.0, 0.0]            # left, right

    def set_duty(self, wheel: int, duty: float) -> None:
        if isinstance(duty, bool) or not isinstance(duty, (int, float)) or not -1.0 <= duty <= 1.0:
            raise ValueError(f"duty {duty!r}: expected a number in [-1, 1]")
        self.duty[wheel] = float(duty)

    def advance_to(self, t_ns: int) -> None:
        """Integrate to ``t_ns`` with the duties held, on the ``step_ns`` grid (a last step
        ends at ``t_ns`` itself when that is off the grid)."""
        if t_ns < self.t_ns:
            raise ValueError(f"advance_to({t_ns}): the model is at {self.t_ns} ns already")
        step = self.p.step_ns
        while self.t_ns < t_ns:
            end = min((self.t_ns // step + 1) * step, t_ns)
            self._step((end - self.t_ns) / 1e9)
            self.t_ns = end

    def _step(self, h_s: float) -> None:
        supply, (left, right) = self.p.supply_voltage, self.duty
        self.v, s = self.translation.step(self.v, (right + left) * supply, h_s)
        self.w, dth = self.rotation.step(self.w, (right - left) * supply, h_s)
        half, r = self.p.track_width / 2, self.p.wheel_radius
        self.phi[0] += (s - half * dth) / r
        self.phi[1] += (s + half * dth) / r
        # along the arc of the step's mean speeds: chord length s * sinc(dth / 2)
        chord = s if abs(dth) < 1e-12 else s * math.sin(dth / 2) / (dth / 2)
        heading = self.theta + dth / 2
        self.x += chord * math.cos(heading)
        self.y += chord * math.sin(heading)
        self.theta += dth

    def wheel_speeds(self) -> tuple[float, float]:
        """(left, right) wheel speeds in rad/s."""
        half, r = self.p.track_width / 2, self.p.wheel_radius
        return (self.v - half * self.w) / r, (self.v + half * self.w) / r

    def encoder_counts(self) -> list[int]:
        """(left, right) quadrature counts since power-on (not wrapped: the board's counters wrap)."""
        per_rad = self.p.encoder_counts_per_rev / (2 * math.pi)
        return [math.floor(phi * per_rad) for phi in self.phi]

    def pose(self) -> tuple[float, float, float]:
        return self.x, self.y, self.theta
