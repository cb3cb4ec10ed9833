"""The firmware's CAN driver: DBC frames in and out of the CAN block.

Frames the DBC does not describe, that do not decode, or that the mbed does not send
(the DBC's senders) are counted and ignored; they never reach a task, and only a valid
frame from the mbed feeds the CAN watchdog (``last_mbed_rx_ns``), so a tool babbling an
unknown ID cannot keep a robot whose gateway is gone running.
"""

from __future__ import annotations

import logging
from typing import Any

from nodes.contract import can_frames as codec
from nodes.psoc.peripherals.can_controller import CanController

log = logging.getLogger(__name__)
MBED = "MBED"      # the gateway's node name in the DBC


class CanLink:
    def __init__(self, controller: CanController, clock, on_reject=None) -> None:
        self.controller = controller
        self._clock = clock
        # the node's malformed count, which logs each with its virtual time
        self._on_reject = on_reject or (lambda t_ns, why: log.warning("t=%d ns: ignored CAN frame: %s", t_ns, why))
        self.rx_errors = 0
        self.last_mbed_rx_ns: int | None = None   # the CAN watchdog's clock
        self._from_mbed = codec.frames_sent_by(MBED)

    def poll(self) -> list[tuple[str, dict[str, Any]]]:
        """Every valid frame from the mbed waiting in the RX FIFO, decoded."""
        frames = []
        while (entry := self.controller.receive()) is not None:
            t_ns, msg = entry
            try:
                name, signals = codec.decode(msg)
                if name not in self._from_mbed:
                    raise codec.FrameError(f"0x{msg.arbitration_id:03X}: {name} is not a frame the mbed sends")
            except codec.FrameError as err:
                self.rx_errors += 1
                self._on_reject(self._clock(), str(err))
                continue
            self.last_mbed_rx_ns = t_ns
            frames.append((name, signals))
        return frames

    def send(self, name: str, signals: dict[str, Any]) -> None:
        self.controller.send(codec.encode(name, signals, timestamp=self._clock() / 1e9))
