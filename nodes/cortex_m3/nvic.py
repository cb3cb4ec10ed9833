"""The exception model of ARMv7-M (ARM DDI 0403, B1.5): which exception the core takes
next, given the pending and active ones, their priorities and the masks.

Priorities: reset -3, NMI -2, HardFault -1 fixed; the others from the NVIC's IPR bytes
(external interrupts) and the SCB's SHPR bytes (SVCall, PendSV, SysTick, ...), of which
the top ``priority_bits`` bits are implemented (5 on the LPC17xx, UM10360's NVIC chapter). AIRCR's
PRIGROUP splits a priority into the group priority (which decides preemption) and the
subpriority (which only orders pending exceptions of one group priority); among equals the
lowest exception number wins (B1.5.4).

The execution priority is the highest (numerically lowest) group priority of the active
exceptions, boosted by PRIMASK (to 0), BASEPRI and FAULTMASK (to -1); Thread mode with no
mask runs below every exception. A pending exception is taken when its group priority is
higher than the execution priority: in Thread mode, by preemption of a handler, or, at a
handler's return, by tail-chaining (the Cortex-M3 Technical Reference Manual, exceptions chapter).
"""

from __future__ import annotations

RESET, NMI, HARDFAULT, MEMMANAGE, BUSFAULT, USAGEFAULT = 1, 2, 3, 4, 5, 6
SVCALL, DEBUGMON, PENDSV, SYSTICK = 11, 12, 14, 15
IRQ0 = 16
THREAD_PRIORITY = 256           # below every exception
FIXED_PRIORITY = {RESET: -3, NMI: -2, HARDFAULT: -1}    # ARMv7-M B1.5.4: fixed above every configurable one


class Nvic:
    def __init__(self, irq_count: int, priority_bits: int) -> None:
        self.irq_count = irq_count
        self.priority_mask = (0xFF << (8 - priority_bits)) & 0xFF
        self.priority = [0] * (IRQ0 + irq_count)      # the byte as written, implemented bits only
        self.enabled = [False] * (IRQ0 + irq_count)
        for number in (NMI, HARDFAULT, SVCALL, DEBUGMON, PENDSV, SYSTICK):
            self.enabled[number] = True
        self.pending: set[int] = set()
        self.active: list[int] = []                  # in the order they were entered (nesting)
        self.prigroup = 0
        self.primask = False
        self.faultmask = False
        self.basepri = 0
        self.levels: dict[int, bool] = {}            # external interrupt lines held high

    # ------------------------------------------------------------------ priorities
    def set_priority(self, number: int, value: int) -> None:
        if number >= MEMMANAGE:
            self.priority[number] = value & self.priority_mask

    def fixed_or_set(self, number: int) -> int:
        return FIXED_PRIORITY.get(number, self.priority[number])

    def _group_of(self, priority: int) -> int:
        """A priority's group priority under PRIGROUP (its subpriority bits cleared)."""
        return priority & (0xFF << (self.prigroup + 1)) & 0xFF

    def group(self, number: int) -> int:
        p = self.fixed_or_set(number)
        return p if p < 0 else self._group_of(p)

    def execution_priority(self, masks: bool = True) -> int:
        running = min((self.group(n) for n in self.active), default=THREAD_PRIORITY)
        if masks:
            if self.faultmask:
                running = min(running, -1)
            if self.primask:
                running = min(running, 0)
            if self.basepri:
                running = min(running, self._group_of(self.basepri))
        return running

    # ------------------------------------------------------------------ pending
    def pend(self, number: int) -> None:
        self.pending.add(number)

    def set_level(self, irq: int, level: bool) -> None:
        """An external interrupt line (level-sensitive, as the LPC17xx peripherals' are):
        held high, the interrupt is pending again whenever it is not active."""
        self.levels[irq] = level
        if level and IRQ0 + irq not in self.active:
            self.pending.add(IRQ0 + irq)

    def highest_pending(self) -> int | None:
        """The enabled pending exception taken first: group priority, then subpriority, then number."""
        candidates = [n for n in self.pending if self.enabled[n]]
        if not candidates:
            return None
        return min(candidates, key=lambda n: (self.group(n), self.fixed_or_set(n), n))

    def next_to_take(self, masks: bool = True) -> int | None:
        """The pending exception that preempts what runs now, if any."""
        best = self.highest_pending()
        return best if best is not None and self.group(best) < self.execution_priority(masks) else None

    def enter(self, number: int) -> None:
        self.pending.discard(number)
        self.active.append(number)

    def leave(self, number: int) -> None:
        if number in self.active:
            self.active.remove(number)
        if number >= IRQ0 and self.levels.get(number - IRQ0):
            self.pending.add(number)         # the line is still high: pending again (B3.4.1)

    @property
    def current(self) -> int:
        """IPSR: the exception being handled, 0 in Thread mode."""
        return self.active[-1] if self.active else 0
