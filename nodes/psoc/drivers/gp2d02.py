"""Driver of the eight Sharp GP2D02: one shared Vin line, eight Vout pins.

``read`` is the bit-banged read-out as a kernel-call generator (``values = yield
from driver.read()``): eight clocks on Vin, each phase a busy wait (CyDelayUs), the
eight Vout pins sampled after every falling edge, MSB first.
"""

from __future__ import annotations

from typing import Callable

from nodes.psoc.peripherals.gpio import OutputPin
from nodes.rtos import compute

SENSORS = 8
INVALID = 0xFF     # all ones: the sensor released Vout (it reset), the firmware flags it


class Gp2d02Driver:
    def __init__(self, vin: OutputPin, vout: Callable[[int], int], clock_half_ns: int) -> None:
        self.vin = vin
        self.vout = vout
        self.clock_half_ns = clock_half_ns

    def start(self) -> None:
        """Vin low: every sensor starts a measurement."""
        self.vin.write(0)

    def ready(self) -> bool:
        """Vout high on every sensor: the results are ready."""
        return all(self.vout(i) for i in range(SENSORS))

    def read(self):
        values = [0] * SENSORS
        for _ in range(8):
            self.vin.write(1)
            yield compute(self.clock_half_ns)
            self.vin.write(0)
            yield compute(self.clock_half_ns)
            values = [(v << 1) | self.vout(i) for i, v in enumerate(values)]
        self.vin.write(1)                      # end of the cycle: Vin idles high
        return values
