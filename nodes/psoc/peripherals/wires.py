"""The PSoC's pins toward the robot, and what the robot's devices show on them.

Outputs (PWM/DIR to the H-bridges, the GP2D02 measurement start) are recorded as
``(t_ns, signal, value)`` changes, stamped with the virtual time they happen; the
PSoC node hands them to the hub. Inputs arrive as the plant's sensor frame, sampled
at the instant a read asked for it, and are latched into ``PlantInputs``, which the
input peripherals (QuadDec, ADC, I2C, GPIO) read. Each read measures how old the
sample it uses is (``max_age_ns``: 0 when every read sees its own instant).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable



class Wires:
    def __init__(self, clock: Callable[[], int]) -> None:
        self._clock = clock
        self._changes: list[tuple[int, str, Any]] = []

    def drive(self, name: str, value: Any) -> None:
        self._changes.append((self._clock(), name, value))

    def take_changes(self) -> list[tuple[int, str, Any]]:
        out, self._changes = self._changes, []
        return out


@dataclass
class PlantInputs:
    """The latest sensor frame from the plant (see plant/participant.py)."""

    encoder_counts: tuple[int, int, int] = (0, 0, 0)
    accelerometer_v: tuple[float, float] = (1.65, 1.65)
    compass_registers: bytes = bytes(16)
    gp2d02_bytes: list[int] = field(default_factory=lambda: [0] * 8)
    t_ns: int = 0
    clock: Callable[[], int] | None = None
    max_age_ns: int = 0
    reads: int = 0

    def _read(self) -> None:
        if self.clock is not None:
            self.reads += 1
            age = self.clock() - self.t_ns
            if age > self.max_age_ns:
                self.max_age_ns = age

    def counts(self, encoder: int) -> int:
        self._read()
        return self.encoder_counts[encoder]

    def volts(self, channel: int) -> float:
        self._read()
        return self.accelerometer_v[channel]

    def registers(self) -> bytes:
        self._read()
        return self.compass_registers

    def update(self, t_ns: int, frame: dict[str, Any]) -> None:
        self.t_ns = t_ns
        self.encoder_counts = tuple(frame["encoders"])
        self.accelerometer_v = tuple(frame["accel_v"])
        self.compass_registers = bytes(frame["cmps03"])
        self.gp2d02_bytes = list(frame["gp2d02"])
