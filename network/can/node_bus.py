"""The CAN line of a node inside the emulation, behind python-can's BusABC.

Firmware and gateway code call ``send``/``recv`` exactly as they would on any
python-can bus; underneath, a frame sent is stamped with the node's virtual time
and leaves through the participant's outbox to the hub's CAN medium, and a frame
delivered by the medium is queued for ``recv`` at its end-of-frame time.
"""

from __future__ import annotations

from collections import deque
from typing import Callable

import can

from network.window import CAN, Envelope


def to_wire(msg: can.Message) -> list:
    return [msg.arbitration_id, msg.is_extended_id, msg.is_remote_frame, msg.dlc, bytes(msg.data)]


def from_wire(payload: list, t_ns: int, channel: str = "axebot") -> can.Message:
    arbitration_id, extended, remote, dlc, data = payload
    return can.Message(timestamp=t_ns / 1e9, arbitration_id=arbitration_id, is_extended_id=extended,
                       is_remote_frame=remote, dlc=dlc, data=data, channel=channel, is_rx=True)


class WindowCanBus(can.BusABC):
    """A node's connection to the emulated bus; ``clock()`` gives its virtual time (ns)."""

    def __init__(self, channel: str, clock: Callable[[], int],
                 on_send: Callable[[], None] | None = None, **kwargs) -> None:
        self._clock = clock
        self._on_send = on_send       # the node's hook: a send ends its window after this instant
        self._rx: deque[can.Message] = deque()
        self._tx: list[Envelope] = []
        self.channel_info = f"axebot emulated CAN ({channel})"
        super().__init__(channel=channel, **kwargs)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._tx.append(Envelope(self._clock(), CAN, to_wire(msg)))
        if self._on_send is not None:
            self._on_send()

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        # virtual time does not pass while firmware waits, so never block: callers poll
        return (self._rx.popleft() if self._rx else None), False

    def deliver(self, t_ns: int, payload: list) -> None:
        """The medium hands a frame to this node; the node takes it with ``recv(timeout=0)``."""
        self._rx.append(from_wire(payload, t_ns, self.channel_info))

    def has_outbox(self) -> bool:
        return bool(self._tx)

    def take_outbox(self) -> list[Envelope]:
        out, self._tx = self._tx, []
        return out

    def shutdown(self) -> None:
        super().shutdown()
        self._rx.clear()
