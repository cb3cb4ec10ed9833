"""Hardware timers: a PSoC Timer block whose terminal count pends an interrupt.

The paper's control loops are released this way (§5: T_C = 50 ms for the
kinematic controller, T_M = 10 ms for the motors): the Timer's TC raises an IRQ,
the ISR gives a binary semaphore, the task waiting on it runs.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from network.errors import ConfigError

if TYPE_CHECKING:
    from .kernel import Kernel


class PeriodicTimer:
    """A free-running PSoC Timer: pends ``isr`` at offset_ns + k * period_ns.

    Times are absolute virtual times (k >= 0, only instants >= now when the timer
    is created). ``isr`` defaults to the timer's own name.
    """

    def __init__(self, kernel: "Kernel", name: str, period_ns: int, offset_ns: int = 0,
                 isr: str | None = None) -> None:
        if type(period_ns) is not int or period_ns <= 0:
            raise ConfigError(f"timer {name!r}: period_ns={period_ns!r} must be a positive int")
        if type(offset_ns) is not int or offset_ns < 0:
            raise ConfigError(f"timer {name!r}: offset_ns={offset_ns!r} must be a non-negative int")
        self.kernel = kernel
        self.name = name
        self.period_ns = period_ns
        self.isr = isr if isr is not None else name
        kernel.interrupt(self.isr)            # fail now if the ISR does not exist
        first = offset_ns
        if first < kernel.now_ns:
            first += -(-(kernel.now_ns - first) // period_ns) * period_ns
        self.next_ns = first
        self.fired = 0
        self._running = True
        kernel.schedule_hardware(first, self._terminal_count)

    def _terminal_count(self) -> None:
        if not self._running:
            return
        self.fired += 1
        self.kernel.pend_interrupt(self.isr)
        self.next_ns += self.period_ns
        self.kernel.schedule_hardware(self.next_ns, self._terminal_count)

    def stop(self) -> None:
        """Timer_Stop: no further terminal counts."""
        self._running = False
