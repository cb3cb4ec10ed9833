"""Encoder driver: wheel angle increments from the wrapping quadrature counters.

``read_increments`` is a kernel-call generator (``dphi = yield from
driver.read_increments()``): the counters are read at the instant the task reaches
them, with the plant's sample of that instant (``sample_inputs``).
"""

from __future__ import annotations

import math

from nodes.psoc.peripherals.quaddec import QuadDec
from nodes.rtos import sample_inputs


class EncoderDriver:
    def __init__(self, decoders: list[QuadDec], counts_per_wheel_rev: int) -> None:
        self.decoders = decoders
        self.rad_per_count = 2 * math.pi / counts_per_wheel_rev
        self._last = [d.get_counter() for d in decoders]   # power-on: every counter reads 0

    def read_increments(self):
        """Δφ per wheel (rad) since the last call; correct across counter wrap-around."""
        yield sample_inputs()
        out = []
        for i, dec in enumerate(self.decoders):
            now = dec.get_counter()
            modulus = 1 << dec.counter_bits
            delta = (now - self._last[i] + modulus // 2) % modulus - modulus // 2
            self._last[i] = now
            out.append(delta * self.rad_per_count)
        return tuple(out)
