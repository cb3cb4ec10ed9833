"""The LPC17xx UART0 (UM10360 chapter 14) as far as a firmware's log needs: the divisor
latches and LCR give the frame (baud = PCLK / (16 * DL * (1 + DIVADDVAL/MULVAL))), THR
feeds a 16-byte transmit FIFO whose bytes leave the wire one frame time after another, and
LSR's THRE/TEMT tell the firmware when there is room. Each byte is written to the node's
``<node>_uart.log`` as it leaves the wire. Receiving and the UART's interrupts are not
modelled (IIR reads "no interrupt pending")."""

from __future__ import annotations

from collections import deque
from typing import Callable

from nodes.cortex_m3.device import Device

DLAB = 0x80
THRE, TEMT = 1 << 5, 1 << 6
FIFO_BYTES = 16


class LpcUart(Device):
    name = "uart0"
    base = 0x4000C000
    size = 0x4000

    def __init__(self, board, pclk_hz: Callable[[], int], sink: Callable[[int, bytes], None]) -> None:
        super().__init__(board)
        self._pclk_hz = pclk_hz
        self._sink = sink               # (cycle the byte leaves the wire, the byte)
        self.dll, self.dlm, self.lcr, self.ier, self.fdr, self.scr = 1, 0, 0x03, 0, 0x10, 0
        self._starts: deque[int] = deque()      # when each byte not yet on the wire starts
        self.wire_free = 0
        self.bytes_sent = self.overruns = 0
        self.text = bytearray()

    def frame_cycles(self) -> int:
        bits = 1 + 5 + (self.lcr & 3) + (1 if self.lcr & 4 else 0) + 1 + (1 if self.lcr & 8 else 0)
        divisor = max(1, self.dlm << 8 | self.dll)
        divadd, mul = self.fdr & 0xF, max(1, self.fdr >> 4 & 0xF)
        # cycles per bit = CCLK / baud = CCLK * 16 * DL * (MULVAL + DIVADDVAL) / (PCLK * MULVAL)
        numerator = self.board.clock_hz * 16 * divisor * (mul + divadd) * bits
        return -(-numerator // (self._pclk_hz() * mul))

    def _waiting(self, now: int) -> int:
        while self._starts and self._starts[0] <= now:
            self._starts.popleft()
        return len(self._starts)

    def read_word(self, offset: int) -> int:
        if offset == 0x00:
            return self.dll if self.lcr & DLAB else 0
        if offset == 0x04:
            return self.dlm if self.lcr & DLAB else self.ier
        if offset == 0x08:
            return 0xC1                                  # FIFOs on, no interrupt pending
        if offset == 0x0C:
            return self.lcr
        if offset == 0x14:
            now = self.board.cycle
            return (THRE if self._waiting(now) == 0 else 0) | (TEMT if now >= self.wire_free else 0)
        if offset == 0x1C:
            return self.scr
        if offset == 0x28:
            return self.fdr
        return 0

    def write_word(self, offset: int, value: int) -> None:
        value &= 0xFF
        if offset == 0x00:
            if self.lcr & DLAB:
                self.dll = value
            else:
                self._transmit(value)
        elif offset == 0x04:
            if self.lcr & DLAB:
                self.dlm = value
            else:
                self.ier = value & 0x7
        elif offset == 0x0C:
            self.lcr = value
        elif offset == 0x1C:
            self.scr = value
        elif offset == 0x28:
            self.fdr = value

    def _transmit(self, byte: int) -> None:
        now = self.board.cycle
        if self._waiting(now) >= FIFO_BYTES:
            self.overruns += 1
            return
        start = max(now, self.wire_free)
        self.wire_free = start + self.frame_cycles()
        self._starts.append(start)
        self.bytes_sent += 1
        self.text.append(byte)
        del self.text[:-200]
        self._sink(self.wire_free, bytes([byte]))

    def last_line(self) -> str:
        lines = bytes(self.text).decode("ascii", "replace").replace("\r", "").split("\n")
        return next((line for line in reversed(lines) if line.strip()), "")

    def status(self) -> dict:
        return {"uart_bytes": self.bytes_sent, "uart_last_line": self.last_line()}
