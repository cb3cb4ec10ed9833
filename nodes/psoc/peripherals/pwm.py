"""PWM blocks driving the Acroname H-bridges (PSoC Creator ``PWM_WriteCompare``).

A compare value over the period gives the duty; a DIR pin gives the sign. Every
change is a signal to the plant and a pin record in the kernel trace (VCD).
"""

from __future__ import annotations

from nodes.psoc.peripherals.wires import Wires


class PwmBlock:
    def __init__(self, index: int, wires: Wires, trace_pin, period_counts: int = 1000) -> None:
        self.index = index
        self.period_counts = period_counts
        self._wires = wires
        self._trace_pin = trace_pin
        self.compare = 0
        self.direction = 1
        self.brake = False

    def write_compare(self, compare: int) -> None:
        """PWM_WriteCompare: duty = compare / period (clamped to the period, as the hardware does)."""
        self._set(max(0, min(self.period_counts, int(compare))), self.direction, self.brake)

    def write_direction(self, forward: bool) -> None:
        self._set(self.compare, 1 if forward else -1, self.brake)

    def write_brake(self, brake: bool) -> None:
        self._set(self.compare, self.direction, bool(brake))

    def _set(self, compare: int, direction: int, brake: bool) -> None:
        if (compare, direction, brake) == (self.compare, self.direction, self.brake):
            return
        self.compare, self.direction, self.brake = compare, direction, brake
        self._wires.drive("bridge", [self.index, compare / self.period_counts, direction, brake])
        self._trace_pin(f"psoc.pwm{self.index + 1}", compare * direction)
