"""The diffbot's CAN frames: ``diffbot.dbc`` is their one definition."""

from __future__ import annotations

from pathlib import Path

from network.can.dbc import DbcCodec

DBC = Path(__file__).with_name("diffbot.dbc")
CODEC = DbcCodec(DBC)
MODES = ("idle", "running", "watchdog")     # MotorStatus.mode's value table


def clamp_signal(message: str, signal: str, value: float) -> float:
    """``value`` inside what ``message.signal`` carries (the DBC's [min|max])."""
    low, high = CODEC.signal_range(message, signal)
    return min(high, max(low, value))
