"""Motor driver: a wheel voltage command becomes PWM duty and direction."""

from __future__ import annotations

from nodes.psoc.peripherals.pwm import PwmBlock


class MotorDriver:
    def __init__(self, pwms: list[PwmBlock], v_bat: float) -> None:
        self.pwms = pwms
        self.v_bat = v_bat

    def set_voltage(self, wheel: int, volts: float) -> None:
        """duty = |V| / V_bat (sign-magnitude drive of the Acroname bridge)."""
        pwm = self.pwms[wheel]
        duty = min(1.0, abs(volts) / self.v_bat)
        pwm.write_direction(volts >= 0)
        pwm.write_compare(round(duty * pwm.period_counts))

    def stop(self) -> None:
        for wheel in range(len(self.pwms)):
            self.set_voltage(wheel, 0.0)
