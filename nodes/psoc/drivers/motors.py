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
        pwm.write_brake(False)
        pwm.write_direction(volts >= 0)
        pwm.write_compare(round(duty * pwm.period_counts))

    def brake(self) -> None:
        """Both low-side switches on (the bridge's BRAKE input): the wheels stop short."""
        for pwm in self.pwms:
            pwm.write_compare(0)
            pwm.write_brake(True)
