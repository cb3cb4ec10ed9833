"""GPIO output pins (PSoC Creator ``Pin_Write``): a level, a trace record, listeners.

A pin drives whatever is wired to it: here the GP2D02 interface listens to the
Vin line. Every change is a ``pin`` record in the kernel trace, so it shows in
the VCD beside the task states.
"""

from __future__ import annotations

from typing import Callable


class OutputPin:
    def __init__(self, name: str, trace_pin: Callable[[str, int], None], level: int = 1) -> None:
        self.name = name
        self.level = level
        self._trace_pin = trace_pin
        self._listeners: list[Callable[[int], None]] = []

    def connect(self, listener: Callable[[int], None]) -> None:
        self._listeners.append(listener)

    def write(self, level: int) -> None:
        level = 1 if level else 0
        if level == self.level:
            return
        self.level = level
        self._trace_pin(self.name, level)
        for listener in self._listeners:
            listener(level)
