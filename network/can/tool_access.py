"""Who may write on a run's CAN bus from outside, and how much.

A run's bus is read-only to tools unless the user opened it for writing
(``axebot up --can-write``, ``axebot prepare --can-write``; the hub's ``--can-write``).
Then the hub makes a token for the run, ``<run>/credentials/can_token`` (mode 0600, in
the run's 0700 credentials folder, never reused), and a socketcand client may send only
after opening the bus with it (``< open can0 TOKEN >``, docs/can.md). A client that opened
without it, or a bus opened for nobody, gets ``< error ... >`` for every ``send`` and
nothing reaches the bus.

:class:`ToolGate` is the hub's side of what comes in: each round it takes the frames the
endpoints (and a ``--vcan`` mirror, when writing is allowed) hold, lets at most
``TOOL_TX_QUEUE`` of them wait in the tools' controller (a SocketCAN interface's transmit
queue: more is dropped and counted, as the kernel's ``ENOBUFS``) and at most
``TOOL_RATE_PER_S`` a virtual second on average (bursts of ``TOOL_TX_QUEUE``): every frame
a node receives costs the emulator a window, so a flood at the bus's full rate would slow
virtual time to a crawl. Each admitted frame is logged in ``inputs.jsonl`` at its
instant, so ``axebot replay`` sends it again there.
"""

from __future__ import annotations

import secrets
from pathlib import Path
from typing import Any

from network import runs
from network.access import CREDENTIALS_DIR, private_folder, write_private
from network.errors import UserError
from network.rate import RateGate

TOKEN_FILE = "can_token"
TOOLS_NODE = "tools"
TOOL_TX_QUEUE = 64         # frames a tool may have waiting for the bus, per bus
TOOL_RATE_PER_S = 200      # frames per virtual second, per bus: about what its own nodes send (idle ~95/s)


def token_path(run_dir: Path) -> Path:
    return Path(run_dir) / CREDENTIALS_DIR / TOKEN_FILE


def write_requested(run_dir: Path, flag: bool) -> bool:
    """The hub's ``--can-write``, or a prepared run's ``"can_write": true`` in run.json."""
    if flag:
        return True
    try:
        return runs.read_run(run_dir).data.get("can_write") is True
    except UserError:
        return False


def open_for_writing(run_dir: Path, writable: bool) -> str | None:
    """A new token for writing on this run's buses (one for every robot's), or None for a
    read-only run, whose token file (if an earlier hub of a reused run directory left one)
    is removed so no tool offers it."""
    path = token_path(run_dir)
    if not writable:
        path.unlink(missing_ok=True)
        return None
    token = secrets.token_urlsafe(24)
    private_folder(path.parent)
    write_private(path, token + "\n")
    return token


def read_token(run_dir: Path) -> str | None:
    """The run's CAN token, or None where there is none or this user may not read it."""
    try:
        token = token_path(run_dir).read_text().strip()
    except (OSError, UnicodeDecodeError):
        return None
    return token or None


class ToolGate:
    """Frames from tools into the media, bounded, counted and logged (see the module docstring)."""

    def __init__(self, media: Any, inputs: Any, writable: bool) -> None:
        self.media, self.inputs, self.writable = media, inputs, writable
        self.admitted = 0
        self.dropped = 0          # the tools' transmit queue was full
        self.over_rate = 0        # beyond TOOL_RATE_PER_S
        self._rate = RateGate(TOOL_RATE_PER_S, TOOL_TX_QUEUE)        # per bus
        self.ignored_vcan = 0     # frames written to the --vcan interface of a read-only run

    def admit(self, t_ns: int, frames: list, bus_index: int = 0, source: str = "socketcand") -> None:
        if not frames:
            return
        bus = self.media.buses[bus_index]
        room = max(0, TOOL_TX_QUEUE - bus.node_state(TOOLS_NODE)["tx_pending"])
        rate_room = self._rate.available(bus_index, t_ns)
        taken = frames[:min(room, rate_room)]
        self.dropped += max(0, min(len(frames), rate_room) - room)
        self.over_rate += max(0, len(frames) - max(len(taken), rate_room))
        self._rate.spend(bus_index, t_ns, len(taken))
        self.media.submit_tool_frames(t_ns, taken, bus_index=bus_index)
        name, robot = self.media.bus_labels[bus_index]
        first = self.media.bus_labels[0][0]
        for msg in taken:
            self.inputs.can_frame(t_ns, msg, robot, source, bus=None if name == first else name)
        self.admitted += len(taken)

    def admit_vcan(self, t_ns: int, frames: list) -> None:
        """A kernel interface any local process may write to: admitted only on a writable bus."""
        if self.writable:
            self.admit(t_ns, frames, source="vcan")
        else:
            self.ignored_vcan += len(frames)

    def status(self, servers: list) -> dict[str, Any]:
        return {"writable": self.writable, "admitted": self.admitted, "dropped_tx_queue_full": self.dropped,
                "dropped_over_rate": self.over_rate,
                "dropped_endpoint_queue_full": sum(s.dropped_tool_frames for s in servers),
                "refused_read_only": sum(s.refused_sends for s in servers),
                "refused_handshakes": sum(s.refused_opens for s in servers),
                "ignored_vcan": self.ignored_vcan}
