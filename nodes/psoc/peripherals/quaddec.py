"""Quadrature decoders (PSoC Creator ``QuadDec_GetCounter``), x4 resolution.

The counter has a fixed width and wraps like the hardware register: a 16-bit
decoder reads −32768..32767. The firmware must difference readings modulo the
width; the driver does.
"""

from __future__ import annotations

from nodes.psoc.peripherals.wires import PlantInputs


class QuadDec:
    def __init__(self, index: int, inputs: PlantInputs, counter_bits: int = 16) -> None:
        if counter_bits not in (8, 16, 32):
            raise ValueError(f"QuadDec counter width {counter_bits}: PSoC offers 8, 16 or 32 bits")
        self.index = index
        self.counter_bits = counter_bits
        self._inputs = inputs

    def get_counter(self) -> int:
        raw = self._inputs.counts(self.index)
        half = 1 << (self.counter_bits - 1)
        return ((raw + half) % (1 << self.counter_bits)) - half
