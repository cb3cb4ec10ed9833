"""The PSoC's pins toward the robot, and what the robot's devices show on them.

Outputs (PWM/DIR to the H-bridges, the GP2D02 measurement start) are recorded as
``(t_ns, signal, value)`` changes, stamped with the virtual time they happen; the
PSoC node hands them to the hub. Inputs arrive as the
plant's sensor frame once per window and are latched into ``PlantInputs``,
which the input peripherals (QuadDec, ADC, I2C, GPIO) read.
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

    def update(self, t_ns: int, frame: dict[str, Any]) -> None:
        self.t_ns = t_ns
        self.encoder_counts = tuple(frame["encoders"])
        self.accelerometer_v = tuple(frame["accel_v"])
        self.compass_registers = bytes(frame["cmps03"])
        self.gp2d02_bytes = list(frame["gp2d02"])
