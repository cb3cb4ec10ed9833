"""Optional SocketCAN backend: mirror the emulated bus onto a kernel vcan interface.

Only for real-time runs on a machine whose kernel has AF_CAN and a ``vcan0``
(``ip link add dev vcan0 type vcan; ip link set up vcan0``, needs CAP_NET_ADMIN).
Frames the medium delivers are written to vcan0 (so can-utils' ``candump vcan0``
sees them); frames other programs write to vcan0 are read back for the hub to submit
as node "vcan".  SocketCAN does not loop a socket's own frames back to it, so nothing
echoes.  Never the default: :func:`socketcan_available` actually opens a CAN_RAW socket,
because ``hasattr(socket, "AF_CAN")`` is true even where the kernel lacks it.
"""

from __future__ import annotations

import socket

import can


def socketcan_available(channel: str | None = None) -> bool:
    """True when a CAN_RAW socket can be opened (and bound to ``channel`` if given)."""
    try:
        sock = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
    except (AttributeError, OSError):
        return False
    try:
        if channel is not None:
            sock.bind((channel,))
        return True
    except OSError:
        return False
    finally:
        sock.close()


class VcanBridge:
    """Mirror of the medium on a SocketCAN interface."""

    def __init__(self, channel: str = "vcan0") -> None:
        self.channel = channel
        self._bus: can.BusABC | None = None

    def start(self) -> "VcanBridge":
        if not socketcan_available(self.channel):
            raise can.CanInitializationError(
                f"SocketCAN interface {self.channel} is not available on this kernel; the emulator "
                "runs without it (socketcand endpoint and the axebot plugin need no kernel support)")
        self._bus = can.Bus(interface="socketcan", channel=self.channel, receive_own_messages=False)
        return self

    def mirror(self, msg: can.Message) -> None:
        """Write one delivered bus frame to the kernel interface."""
        self._bus.send(can.Message(arbitration_id=msg.arbitration_id, is_extended_id=msg.is_extended_id,
                                   is_remote_frame=msg.is_remote_frame, dlc=msg.dlc, data=msg.data))

    def drain(self) -> list[can.Message]:
        """Frames other programs wrote to the interface since the last call."""
        frames = []
        while (msg := self._bus.recv(0)) is not None:
            frames.append(msg)
        return frames

    def close(self) -> None:
        if self._bus is not None:
            self._bus.shutdown()
            self._bus = None
