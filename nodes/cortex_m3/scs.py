"""The System Control Space at 0xE000E000 (ARM DDI 0403, B3.2-B3.4): SysTick, the NVIC's
enable/pending/active/priority registers, the SCB's ICSR, VTOR, AIRCR, SCR, CCR, SHPR and
STIR. What the registers change is in :mod:`nodes.cortex_m3.nvic`; a write that may let an
exception in at once ends the core's slice so the core looks before the next instruction
block."""

from __future__ import annotations

from nodes.cortex_m3.device import Device
from nodes.cortex_m3.nvic import IRQ0, NMI, PENDSV, SYSTICK, Nvic
from nodes.cortex_m3.systick import SysTick

CPUID_M3_R2P1 = 0x412FC231        # a Cortex-M3 r2p1's CPUID (ARM's implementer code, part 0xC23)
VECTKEY = 0x05FA


class SystemControl(Device):
    name = "scs"
    base = 0xE000E000
    size = 0x1000

    def __init__(self, board, nvic: Nvic, systick: SysTick) -> None:
        super().__init__(board)
        self.nvic = nvic
        self.systick = systick
        self.vtor = 0
        self.scr = 0
        self.ccr = 0x200                  # STKALIGN: 8-byte aligned stack frames

    def _bits(self, first: int, offset: int, test) -> int:
        word = 0
        for bit in range(32):
            n = IRQ0 + (offset - first) * 8 + bit
            if n < len(self.nvic.enabled) and test(n):
                word |= 1 << bit
        return word

    def _each(self, first: int, offset: int, value: int):
        for bit in range(32):
            n = IRQ0 + (offset - first) * 8 + bit
            if value >> bit & 1 and n < len(self.nvic.enabled):
                yield n

    def read(self, offset: int, size: int) -> int:
        nv = self.nvic
        if 0x400 <= offset < 0x400 + nv.irq_count or 0xD18 <= offset < 0xD24:
            first, base = (0x400, IRQ0) if offset < 0xD00 else (0xD18, 4)
            word = 0
            for i in range(size):
                n = base + offset - first + i
                word |= (nv.priority[n] if n < len(nv.priority) else 0) << (8 * i)
            return word
        return super().read(offset, size)

    def write(self, offset: int, size: int, value: int) -> None:
        nv = self.nvic
        if 0x400 <= offset < 0x400 + nv.irq_count or 0xD18 <= offset < 0xD24:
            first, base = (0x400, IRQ0) if offset < 0xD00 else (0xD18, 4)
            for i in range(size):
                n = base + offset - first + i
                if n < len(nv.priority):
                    nv.set_priority(n, value >> (8 * i) & 0xFF)
            self.board.stop_slice()
            return
        super().write(offset, size, value)

    def read_word(self, offset: int) -> int:
        nv = self.nvic
        if 0x10 <= offset < 0x20:
            return self.systick.read(offset - 0x10)
        if offset == 0x004:
            return (nv.irq_count - 1) // 32          # ICTR: INTLINESNUM
        for first, test in ((0x100, lambda n: nv.enabled[n]), (0x180, lambda n: nv.enabled[n]),
                            (0x200, lambda n: n in nv.pending), (0x280, lambda n: n in nv.pending),
                            (0x300, lambda n: n in nv.active)):
            if first <= offset < first + 0x20:
                return self._bits(first, offset, test)
        if offset == 0xD00:
            return CPUID_M3_R2P1
        if offset == 0xD04:
            return self._icsr()
        if offset == 0xD08:
            return self.vtor
        if offset == 0xD0C:
            return 0xFA050000 | nv.prigroup << 8
        if offset == 0xD10:
            return self.scr
        if offset == 0xD14:
            return self.ccr
        return 0

    def _icsr(self) -> int:
        nv = self.nvic
        word = nv.current
        highest = nv.highest_pending()
        if highest is not None:
            word |= highest << 12                        # VECTPENDING
        if any(n >= IRQ0 for n in nv.pending):
            word |= 1 << 22                              # ISRPENDING
        if len(nv.active) <= 1:
            word |= 1 << 11                              # RETTOBASE
        word |= (PENDSV in nv.pending) << 28 | (SYSTICK in nv.pending) << 26 | (NMI in nv.pending) << 31
        return word

    def write_word(self, offset: int, value: int) -> None:
        nv, board = self.nvic, self.board
        if 0x10 <= offset < 0x20:
            self.systick.write(offset - 0x10, value)
            board.stop_slice()
            return
        if 0x100 <= offset < 0x120:
            for n in self._each(0x100, offset, value):
                nv.enabled[n] = True
            board.stop_slice()
        elif 0x180 <= offset < 0x1A0:
            for n in self._each(0x180, offset, value):
                nv.enabled[n] = False
        elif 0x200 <= offset < 0x220:
            for n in self._each(0x200, offset, value):
                nv.pend(n)
            board.stop_slice()
        elif 0x280 <= offset < 0x2A0:
            for n in self._each(0x280, offset, value):
                nv.pending.discard(n)
        elif offset == 0xD04:
            self._write_icsr(value)
        elif offset == 0xD08:
            self.vtor = value & 0xFFFFFF80
        elif offset == 0xD0C and value >> 16 == VECTKEY:
            nv.prigroup = value >> 8 & 7                 # SYSRESETREQ (bit 2) is not modelled
            board.stop_slice()
        elif offset == 0xD10:
            self.scr = value & 0x16
        elif offset == 0xD14:
            self.ccr = value & 0x31B
        elif offset == 0xF00:                            # STIR
            if (value & 0x1FF) < nv.irq_count:
                nv.pend(IRQ0 + (value & 0x1FF))
                board.stop_slice()

    def _write_icsr(self, value: int) -> None:
        nv = self.nvic
        for bit, number in ((31, NMI), (28, PENDSV), (26, SYSTICK)):
            if value >> bit & 1:
                nv.pend(number)
        if value >> 27 & 1:
            nv.pending.discard(PENDSV)
        if value >> 25 & 1:
            nv.pending.discard(SYSTICK)
        self.board.stop_slice()
