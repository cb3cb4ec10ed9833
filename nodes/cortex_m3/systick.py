"""SysTick, the 24-bit system timer of ARMv7-M (ARM DDI 0403, B3.3), counted in core cycles.

Enabled, the counter decrements once a cycle; from 1 it reaches 0, which sets COUNTFLAG
and, with TICKINT, pends the SysTick exception; from 0 it reloads with RVR on the next
cycle, so the interrupt period is RVR+1 cycles. The value is computed when read, never
stepped: a zero instant is the only event. CLKSOURCE=0 (the external reference) is
counted at the core clock as well (the LPC17xx's STCLK pin is not modelled).
"""

from __future__ import annotations

from nodes.cortex_m3.nvic import SYSTICK

ENABLE, TICKINT, CLKSOURCE, COUNTFLAG = 1, 2, 4, 1 << 16


class SysTick:
    def __init__(self, board) -> None:
        self.board = board
        self.csr = CLKSOURCE          # counting the processor clock from reset
        self.rvr = 0
        self.countflag = False
        self._start = 0               # the cycle the counter (re)started at, with value _value0
        self._value0 = 0

    # the counter, computed
    def value(self, cycle: int) -> int:
        if not self.csr & ENABLE:
            return self._value0
        k = cycle - self._start
        if k <= self._value0:
            return self._value0 - k
        if self.rvr == 0:
            return 0
        phase = (k - self._value0) % (self.rvr + 1)
        return 0 if phase == 0 else self.rvr + 1 - phase

    def _next_zero(self, after: int) -> int | None:
        """The first cycle > ``after`` at which the counter steps to 0 from a non-zero value."""
        if not self.csr & ENABLE:
            return None
        first = self._start + self._value0 if self._value0 else None
        if first is not None and first > after:
            return first
        if self.rvr == 0:
            return None
        anchor = self._start + self._value0
        periods = (after - anchor) // (self.rvr + 1) + 1
        return anchor + periods * (self.rvr + 1)

    def _reschedule(self) -> None:
        now = self.board.cycle
        self.board.schedule("systick", self._next_zero(now), self._wrap)

    def _wrap(self) -> None:
        self.countflag = True
        if self.csr & TICKINT:
            self.board.pend_exception(SYSTICK)
        self._reschedule()

    def _restart(self, value: int) -> None:
        self._start, self._value0 = self.board.cycle, value

    # the registers (0xE000E010..0xE000E01C)
    def read(self, offset: int) -> int:
        if offset == 0x0:
            flag = self.countflag
            self.countflag = False            # COUNTFLAG clears when CSR is read
            return self.csr | (COUNTFLAG if flag else 0)
        if offset == 0x4:
            return self.rvr
        if offset == 0x8:
            return self.value(self.board.cycle)
        if offset == 0xC:
            return (self.board.clock_hz // 100 - 1) & 0xFFFFFF    # TENMS: 10 ms at the core clock
        return 0

    def write(self, offset: int, value: int) -> None:
        now = self.board.cycle
        if offset == 0x0:
            was = self.csr & ENABLE
            current = self.value(now)
            self.csr = value & (ENABLE | TICKINT | CLKSOURCE)
            if self.csr & ENABLE and not was:
                self._restart(current)
            elif was and not self.csr & ENABLE:
                self._value0 = current
            self._reschedule()
        elif offset == 0x4:
            current = self.value(now)
            self.rvr = value & 0xFFFFFF
            self._restart(current)
            self._reschedule()
        elif offset == 0x8:                   # any write clears the counter and COUNTFLAG
            self.countflag = False
            self._restart(0)
            self._reschedule()
