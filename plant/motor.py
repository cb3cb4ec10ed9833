"""One drive: battery → Acroname H-bridge → Maxon A-max 19 6 V → 19:1 gearhead → wheel.

Equations (reference §2, §6, §7):

* H-bridge, PWM averaged (carrier 20 kHz ≫ 1/τ_e): V_motor = s·d·V_bat − 2·R_on·i,
  s = ±1 (DIR pin), d = duty. The PWM-low phase shorts the motor through two switches
  (LMD18200-style locked sign-magnitude drive), so the same law holds at d = 0; BRAKE
  forces d = 0 (V_motor = −2·R_on·i). The bridge limits |i| to its current limit.
* Motor, electrical: L di/dt = V − R_a i − k_e ω_m. With τ_e = L/R ≈ 52 µs, far below
  the 1 ms step, the current is algebraic: i = (s·d·V_bat − k_e ω_m)/(R_a + 2 R_on).
* Motor, mechanical: τ_m = k_t i − k_t I₀ sgn(ω_m) (no-load current = Coulomb friction).
* Gearhead and wheel: τ_w = η N τ_m − b_w φ̇ (τ_m N/η when the wheel back-drives
  the motor), with ω_m = N φ̇.

sgn() is regularised (linear below the stiction speed) so that an explicit step stays
stable; see docs/plant.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

from plant.params import PlantParams


def sat(x: float) -> float:
    """The regularised sign: x clipped to [−1, 1] (x already divided by its width)."""
    return 1.0 if x > 1.0 else (-1.0 if x < -1.0 else x)


@dataclass(frozen=True)
class Drive:
    """The three identical drives; all quantities SI, wheel-side speeds in rad/s."""

    kt: float            # N m/A, = ke in V s/rad
    r_armature: float    # ohm
    r_on: float          # ohm, one bridge switch
    ratio: float         # N
    efficiency: float    # η
    i_max: float         # A, bridge current limit
    v_bat: float         # V
    friction: float      # N m at the motor shaft: kt·I0
    wheel_viscous: float  # N m s/rad at the wheel
    eps_wheel: float     # rad/s at the wheel: width of the regularised sgn()

    @classmethod
    def from_params(cls, p: PlantParams) -> "Drive":
        return cls(
            kt=p.motor.torque_constant,
            r_armature=p.motor.resistance,
            r_on=p.bridge.on_resistance,
            ratio=p.gearhead.ratio,
            efficiency=p.gearhead.efficiency,
            i_max=p.bridge.current_limit,
            v_bat=p.battery.voltage,
            friction=p.motor.torque_constant * p.motor.no_load_current,
            wheel_viscous=p.wheel.viscous,
            eps_wheel=p.floor.stiction_speed / p.wheel.radius,
        )

    @property
    def r_loop(self) -> float:
        """Resistance of the current path: R_a + 2·R_on (ohm)."""
        return self.r_armature + 2.0 * self.r_on

    @property
    def damping(self) -> float:
        """Linear wheel-side damping dτ_w/dφ̇ = η N² k_t k_e/(R_a + 2R_on) + b_w (N m s/rad)."""
        return self.efficiency * self.ratio ** 2 * self.kt ** 2 / self.r_loop + self.wheel_viscous

    def current(self, command: float, wheel_speed: float) -> float:
        """Armature current (A) for the signed duty s·d and the wheel speed φ̇ (rad/s)."""
        i = (command * self.v_bat - self.kt * self.ratio * wheel_speed) / self.r_loop
        return self.i_max if i > self.i_max else (-self.i_max if i < -self.i_max else i)

    def torque(self, current: float, wheel_speed: float) -> float:
        """Wheel torque τ_w = g N (k_t i − k_t I₀ sgn ω_m) − b_w φ̇ (N m).

        g = η while the motor drives the wheel and 1/η while the wheel drives the motor
        (braking): the gear loses (1 − η) of the power flowing through it either way.
        Inside the stiction zone g = η^sat(±ω/ε), so g passes 1 continuously at rest."""
        direction = sat(wheel_speed / self.eps_wheel)
        motor = self.kt * current - self.friction * direction
        gain = self.efficiency ** (direction if motor >= 0.0 else -direction)
        return gain * self.ratio * motor - self.wheel_viscous * wheel_speed

    def terminal_voltage(self, command: float, current: float) -> float:
        """V_motor = s·d·V_bat − 2 R_on i (what the motor terminals see)."""
        return command * self.v_bat - 2.0 * self.r_on * current

    def rim_forces(self, commands: tuple[float, float, float], rims: tuple[float, float, float],
                   radius: float) -> tuple[float, float, float]:
        """Rim force τ_w/R (N) of each wheel for the signed duties and rim speeds R·φ̇ (m/s).

        The integrator's hot path: :meth:`current` and :meth:`torque` written out in one
        loop (tests check that both give the same numbers)."""
        kt, r_loop, n, lim, vb, eta, fr, bw, eps = self._constants
        out = []
        for cmd, rim in zip(commands, rims):
            w = rim / radius
            i = (cmd * vb - kt * n * w) / r_loop
            i = lim if i > lim else (-lim if i < -lim else i)
            x = w / eps
            x = 1.0 if x > 1.0 else (-1.0 if x < -1.0 else x)
            motor = kt * i - fr * x
            out.append(((eta ** x if motor >= 0.0 else eta ** -x) * n * motor - bw * w) / radius)
        return out[0], out[1], out[2]

    @cached_property
    def _constants(self) -> tuple[float, ...]:
        return (self.kt, self.r_loop, self.ratio, self.i_max, self.v_bat, self.efficiency,
                self.friction, self.wheel_viscous, self.eps_wheel)
