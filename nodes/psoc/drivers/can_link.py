"""The firmware's CAN driver: DBC frames in and out of the CAN block.

Frames the DBC does not describe, or that do not decode, are counted and
ignored; they never reach a task.
"""

from __future__ import annotations

import logging
from typing import Any

from network.can import codec
from nodes.psoc.peripherals.can_controller import CanController

log = logging.getLogger(__name__)


class CanLink:
    def __init__(self, controller: CanController, clock) -> None:
        self.controller = controller
        self._clock = clock
        self.rx_errors = 0

    def poll(self) -> list[tuple[str, dict[str, Any]]]:
        """Every frame waiting in the RX FIFO, decoded."""
        frames = []
        while (msg := self.controller.receive()) is not None:
            try:
                frames.append(codec.decode(msg))
            except codec.FrameError as err:
                self.rx_errors += 1
                log.warning("t=%d ns: ignored CAN frame: %s", self._clock(), err)
        return frames

    @property
    def last_rx_ns(self) -> int | None:
        """When the controller last received a frame (the CAN watchdog's clock)."""
        return self.controller.last_rx_ns

    def send(self, name: str, signals: dict[str, Any]) -> None:
        self.controller.send(codec.encode(name, signals, timestamp=self._clock() / 1e9))
