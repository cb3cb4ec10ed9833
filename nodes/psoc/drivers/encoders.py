"""Encoder driver: wheel angle increments from the wrapping quadrature counters."""

from __future__ import annotations

import math

from nodes.psoc.peripherals.quaddec import QuadDec


class EncoderDriver:
    def __init__(self, decoders: list[QuadDec], counts_per_wheel_rev: int) -> None:
        self.decoders = decoders
        self.rad_per_count = 2 * math.pi / counts_per_wheel_rev
        self._last = [d.get_counter() for d in decoders]

    def read_increments(self) -> tuple[float, ...]:
        """Δφ per wheel (rad) since the last call; correct across counter wrap-around."""
        out = []
        for i, dec in enumerate(self.decoders):
            now = dec.get_counter()
            modulus = 1 << dec.counter_bits
            delta = (now - self._last[i] + modulus // 2) % modulus - modulus // 2
            self._last[i] = now
            out.append(delta * self.rad_per_count)
        return tuple(out)
