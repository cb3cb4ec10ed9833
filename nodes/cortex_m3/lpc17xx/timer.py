"""An LPC17xx timer/counter (UM10360 chapter 21) in timer mode: the prescaler divides PCLK
by PR+1, TC counts, and each match register MRn with its MCR bits interrupts (MRnI),
resets TC (MRnR: TC is 0 from the next timer clock on) or stops the timer (MRnS) when TC
reaches it. TC is computed when read; a match is the only event. Capture inputs, external
match outputs and counter mode (CTCR) are not modelled."""

from __future__ import annotations

from typing import Callable

from nodes.cortex_m3.device import Device

TIMER_BASES = {0: (0x40004000, 1), 1: (0x40008000, 2), 2: (0x40090000, 3), 3: (0x40094000, 4)}


class LpcTimer(Device):
    size = 0x4000

    def __init__(self, board, index: int, pclk_hz: Callable[[], int]) -> None:
        super().__init__(board)
        self.index = index
        self.name = f"timer{index}"
        self.base, self.irq = TIMER_BASES[index]
        self._pclk_hz = pclk_hz
        self.ir = self.tcr = self.pr = self.mcr = 0
        self.mr = [0, 0, 0, 0]
        self._start = 0                 # the cycle TC was _tc0 (with the prescaler at 0)
        self._tc0 = 0
        self._hold = (0, 0)             # after a reset match: (until this cycle, TC reads this)

    def _tick_cycles(self) -> int:
        return self.board.clock_hz // self._pclk_hz() * (self.pr + 1)

    def tc(self, cycle: int) -> int:
        if cycle < self._hold[0]:
            return self._hold[1]
        if not self.tcr & 1:
            return self._tc0
        return (self._tc0 + (cycle - self._start) // self._tick_cycles()) & 0xFFFFFFFF

    def _freeze(self) -> None:
        now = self.board.cycle
        self._tc0, self._start = self.tc(now), max(now, self._hold[0])

    def _next_match(self, after: int) -> tuple[int, list[int]] | None:
        """The first cycle after ``after`` at which TC reaches a match register with MCR bits."""
        if not self.tcr & 1 or self.tcr & 2:
            return None
        best: tuple[int, list[int]] | None = None
        for n in range(4):
            if not self.mcr >> (3 * n) & 7 or self.mr[n] < self._tc0:
                continue
            cycle = self._start + (self.mr[n] - self._tc0) * self._tick_cycles()
            if cycle <= after:
                continue
            if best is None or cycle < best[0]:
                best = (cycle, [n])
            elif cycle == best[0]:
                best[1].append(n)
        return best

    def _reschedule(self, after: int) -> None:
        found = self._next_match(after)
        self.board.schedule(self.name, None if found is None else found[0], self._match)

    def _match(self) -> None:
        cycle = self.board.cycle
        found = self._next_match(cycle - 1)
        if found is None or found[0] != cycle:
            return
        reset = stop = False
        for n in found[1]:
            bits = self.mcr >> (3 * n) & 7
            if bits & 1:
                self.ir |= 1 << n
            reset |= bool(bits & 2)
            stop |= bool(bits & 4)
        if reset:
            tick = self._tick_cycles()
            self._hold = (cycle + tick, self.mr[found[1][0]])
            self._tc0, self._start = 0, cycle + tick
        if stop:
            self._tc0 = 0 if reset else self.tc(cycle)
            self.tcr &= ~1
        self.board.set_irq(self.irq, bool(self.ir))
        self._reschedule(cycle)

    def read_word(self, offset: int) -> int:
        if offset == 0x00:
            return self.ir
        if offset == 0x04:
            return self.tcr
        if offset == 0x08:
            return self.tc(self.board.cycle)
        if offset == 0x0C:
            return self.pr
        if offset == 0x14:
            return self.mcr
        if 0x18 <= offset < 0x28:
            return self.mr[(offset - 0x18) // 4]
        return 0

    def write_word(self, offset: int, value: int) -> None:
        if offset == 0x00:
            self.ir &= ~value
            self.board.set_irq(self.irq, bool(self.ir))
            return
        self._freeze()
        if offset == 0x04:
            self.tcr = value & 3
            if self.tcr & 2:
                self._tc0, self._hold = 0, (0, 0)
        elif offset == 0x08:
            self._tc0 = value
        elif offset == 0x0C:
            self.pr = value
        elif offset == 0x14:
            self.mcr = value & 0xFFF
        elif 0x18 <= offset < 0x28:
            self.mr[(offset - 0x18) // 4] = value
        self._reschedule(self.board.cycle)
