"""python-can interface ``axebot``: attach any python-can tool to the live emulated bus.

Registered under the ``can.interface`` entry point (pyproject.toml), so while
``axebot up`` runs these work with no other set-up::

    python -m can.logger -i axebot -f bus.log
    python -m can.viewer -i axebot
    cantools monitor nodes/contract/axebot.dbc -i axebot

``channel`` picks the run: ``None`` (default) is the newest live run under
``runs/`` (or ``$AXEBOT_RUNS_ROOT``, or the project's own ``runs/``); a run directory
path or a run id picks another one.  The bus reads ``run.json``'s
``"socketcand": {"host", "port", "channel"}`` and speaks socketcand to the hub with
its own small client (the frame syntax of python-can's ``SocketCanDaemonBus``, whose
handshake cannot carry a token; BusABC contract, python-can 4.x ``can/bus.py``): frames
carry the stamps of the run's can.log (its ``[run] epoch_s`` plus the virtual time).
What socketcand cannot say (RTR, bus state) is not available here.

The bus is read-only unless the run was started with ``--can-write`` and this user can
read the run's token (``credentials/can_token``, mode 0600): then the bus is opened with
it (``< open can0 TOKEN >``) and ``send`` puts frames on the bus. On a read-only bus
``send`` asks the hub, which refuses, and raises ``can.CanOperationError`` with its reason.
"""

from __future__ import annotations

import os
import re
import select
import signal
import socket
import threading
import time
from collections import deque
from pathlib import Path
from typing import Any

import can
from can.interfaces.socketcand.socketcand import (convert_ascii_message_to_can_message,
                                                  convert_can_message_to_ascii_message)

from network import runs
from network.can.socketcand import require_loopback
from network.can.tool_access import read_token
from network.errors import UserError

PROJECT_RUNS = Path(__file__).resolve().parents[2] / "runs"
CONNECT_TIMEOUT_S = 2.0
REPLY_TIMEOUT_S = 5.0
MAX_REPLY = 512              # bytes; the hub's longest reply is ~200
# an error *frame* is ``< error 8-hex-digit-ID SEC.USEC DATA >``; any other ``< error ... >`` is the hub's refusal
_ERROR_FRAME = re.compile(r"< error [0-9A-F]{8} \d+\.\d{6} [0-9A-F]* >")


def runs_roots(runs_root: str | Path | None = None) -> list[Path]:
    """Where to look for runs, most specific first."""
    if runs_root is not None:
        return [Path(runs_root)]
    roots = [Path(os.environ["AXEBOT_RUNS_ROOT"])] if os.environ.get("AXEBOT_RUNS_ROOT") else []
    return roots + [runs.DEFAULT_RUNS_ROOT, PROJECT_RUNS]


def locate_run(channel: Any = None, runs_root: str | Path | None = None) -> runs.RunInfo:
    """The run a tool means by ``channel`` (see the module docstring)."""
    roots = runs_roots(runs_root)
    if channel not in (None, "", "axebot"):
        path = Path(str(channel))
        candidates = [path] + [root / str(channel) for root in roots]
        for candidate in candidates:
            if (candidate / runs.RUN_FILE).exists():
                return runs.find_live_run(candidate)
        raise UserError(f"channel {channel!r}: no run directory or run id of that name "
                        f"(looked in {', '.join(str(r) for r in roots)})")
    errors = []
    for root in dict.fromkeys(roots):
        try:
            return runs.find_live_run(runs_root=root)
        except UserError as err:
            errors.append(str(err))
    raise UserError(errors[0] if errors else "no live run")


def socketcand_endpoint(info: runs.RunInfo, robot: int = 1, bus: str | None = None) -> tuple[str, int, str]:
    """Robot ``robot``'s bus ``bus`` (default: the network's first): robot 1's first bus is
    ``socketcand`` in run.json, a fleet's others are under ``socketcand_robots``, and every
    bus of a network with several under ``socketcand_buses`` (the hub writes those once
    their servers listen)."""
    if bus is not None:
        entry = ((info.data.get("socketcand_buses") or {}).get(bus) or {}).get(str(robot))
    elif robot == 1:
        entry = info.data.get("socketcand")
    else:
        entry = (info.data.get("socketcand_robots") or {}).get(str(robot))
    if not isinstance(entry, dict) or "port" not in entry:
        whose = ("" if robot == 1 else f" for robot {robot}") + ("" if bus is None else f" for bus {bus!r}")
        raise UserError(f"run {info.run_id} publishes no socketcand endpoint{whose} in "
                        f"{info.run_dir / runs.RUN_FILE}")
    host = entry.get("host", "127.0.0.1")
    require_loopback(host)
    return host, int(entry["port"]), entry.get("channel", "can0")


class AxebotBus(can.BusABC):
    """A python-can bus on the emulator's live CAN medium (via its socketcand endpoint)."""

    def __init__(self, channel: Any = None, can_filters=None, runs_root: str | None = None, robot: int | str = 1,
                 bus: str | None = None, **kwargs: Any) -> None:
        try:
            info = locate_run(channel, runs_root)
            host, port, bus_channel = socketcand_endpoint(info, int(robot), bus)
        except (UserError, ValueError) as err:
            raise can.CanInitializationError(
                f"axebot: {err}. Start the emulator with 'axebot up', or pick a run with "
                f"-c RUN_DIR (channel=RUN_DIR)") from None
        _probe(host, port, info.run_id)
        _let_ctrl_c_end_the_tool()
        try:
            self._inner = SocketcandClient(host, port, bus_channel, read_token(info.run_dir))
        except (can.CanError, OSError, TimeoutError) as err:
            raise can.CanInitializationError(f"axebot: run {info.run_id}: socketcand handshake failed: {err}") from None
        self.run = info
        self.writable = self._inner.writer
        self.channel_info = f"axebot run {info.run_id} (socketcand {host}:{port} {bus_channel})"
        self._can_protocol = can.CanProtocol.CAN_20
        super().__init__(channel=channel if channel is not None else info.run_id, can_filters=can_filters, **kwargs)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Queue a frame as node "tools" at the hub's next window (RTR is not expressible).

        On a bus opened read-only, the hub's refusal comes back as CanOperationError."""
        check_sendable(msg)
        try:
            self._inner.send(msg)
        except OSError as err:
            raise can.CanOperationError(f"axebot: send failed: {err}") from err

    def _recv_internal(self, timeout: float | None):
        return self._inner.recv(timeout), False

    def shutdown(self) -> None:
        super().shutdown()
        self._inner.shutdown()

    @staticmethod
    def _detect_available_configs() -> list[dict]:
        found = []
        for root in dict.fromkeys(runs_roots()):
            for path in sorted(root.glob(f"*/{runs.RUN_FILE}")):
                try:
                    info = runs.read_run(path.parent)
                except UserError:
                    continue
                if info.is_live() and "socketcand" in info.data:
                    found.append({"interface": "axebot", "channel": str(path.parent)})
        return found


class SocketcandClient:
    """The rawmode client side of network/can/socketcand.py, with the token handshake.

    Frames are parsed as python-can's socketcand client parses them; a ``< error TEXT >``
    that is not an error frame is the hub refusing something this client sent.
    """

    def __init__(self, host: str, port: int, channel: str, token: str | None) -> None:
        self.writer = token is not None
        self.channel = channel
        self._sock = socket.create_connection((host, port), timeout=CONNECT_TIMEOUT_S)
        self._sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._buffer = ""
        self._frames: deque[can.Message] = deque()
        self._refusals: deque[str] = deque()
        self._echoes = 0
        self._handshake: str | None = None
        self._lock = threading.Lock()
        try:
            self._expect("< hi >")
            self._sock.sendall(f"< open {channel}{' ' + token if token else ''} >".encode("ascii"))
            self._expect("< ok >")
            self._sock.sendall(b"< rawmode >")
            self._expect("< ok >")
        except BaseException:
            self._sock.close()
            raise
        self._sock.settimeout(None)

    def _expect(self, reply: str) -> None:
        """The next handshake reply must be ``reply``; the hub's refusal says why not."""
        deadline = time.monotonic() + REPLY_TIMEOUT_S
        while self._handshake is None and not self._refusals:
            left = deadline - time.monotonic()
            if left <= 0 or not self._pump(left):
                raise can.CanError(f"no {reply} from the hub within {REPLY_TIMEOUT_S:g} s")
        got, self._handshake = self._handshake, None
        if got != reply:
            raise can.CanError(f"expected {reply}, got: {got or self._refusals.popleft()}")

    def _pump(self, timeout: float | None) -> bool:
        """Read what the hub sent (up to ``timeout`` s); False when it closed the connection."""
        readable, _, _ = select.select([self._sock], [], [], timeout)
        if not readable:
            return True
        with self._lock:
            try:
                data = self._sock.recv(65536, socket.MSG_DONTWAIT)
            except BlockingIOError:
                return True             # another thread took it
            if not data:
                return False
            *messages, rest = (self._buffer + data.decode("ascii", "replace")).split(">")
            self._buffer = rest[-MAX_REPLY:]      # an unclosed reply is cut, as the hub cuts commands
            for part in messages:
                start = part.rfind("<")
                if start != -1:
                    self._take(part[start:] + ">")
        return True

    def _take(self, message: str) -> None:
        if message.startswith("< frame ") or _ERROR_FRAME.fullmatch(message):
            msg = convert_ascii_message_to_can_message(message)
            if msg is not None:
                msg.channel = self.channel
                self._frames.append(msg)
        elif message.startswith("< error "):
            self._refusals.append(message[len("< error "):-2])
        elif message == "< echo >":
            self._echoes += 1
        elif message in ("< hi >", "< ok >"):
            self._handshake = message

    def recv(self, timeout: float | None) -> can.Message | None:
        deadline = None if timeout is None else time.monotonic() + timeout
        while not self._frames:
            left = None if deadline is None else deadline - time.monotonic()
            if left is not None and left <= 0:
                return None
            if not self._pump(left):
                raise can.CanOperationError("axebot: the hub closed the connection (the run ended?)")
        return self._frames.popleft()

    def send(self, msg: can.Message) -> None:
        if self._refusals:          # what the hub answered to earlier frames
            count, last = len(self._refusals), self._refusals[-1]
            self._refusals.clear()
            raise can.CanOperationError(f"axebot: frame not sent: the hub refused {count} earlier "
                                        f"frame(s): {last}")
        line = convert_can_message_to_ascii_message(msg).encode("ascii")
        if self.writer:
            self._sock.sendall(line)
            return
        # read-only: the hub says why it refuses; its answer comes before the echo asked after it
        seen = self._echoes
        self._sock.sendall(line + b"< echo >")
        deadline = time.monotonic() + REPLY_TIMEOUT_S
        while self._echoes == seen and time.monotonic() < deadline:
            if not self._pump(max(0.0, deadline - time.monotonic())):
                break
        why = self._refusals.popleft() if self._refusals else "no answer from the hub"
        raise can.CanOperationError(f"axebot: frame not sent: {why}")

    def shutdown(self) -> None:
        self._sock.close()


def check_sendable(msg: can.Message) -> None:
    """Refuse, as python-can's own interfaces do, a frame a CAN controller could not send.

    ``can.Message`` does not check itself unless built with ``check=True``, so without this
    an ID of 0x800 or a DLC that disagrees with the data would reach the hub and be dropped
    there with nothing said to the tool.
    """
    if msg.is_error_frame:
        raise can.CanOperationError("axebot: error frames cannot be sent; a controller signals errors itself")
    if msg.is_remote_frame or msg.is_fd:
        raise can.CanOperationError("axebot: only classical data frames can be sent through socketcand")
    limit = 0x1FFFFFFF if msg.is_extended_id else 0x7FF
    if not 0 <= msg.arbitration_id <= limit:
        kind = "extended" if msg.is_extended_id else "standard"
        raise can.CanOperationError(f"axebot: {kind} ID 0x{msg.arbitration_id:X} is outside 0..0x{limit:X}")
    if len(msg.data) > 8:
        raise can.CanOperationError(f"axebot: {len(msg.data)} data bytes; a classical CAN frame carries at most 8")
    if msg.dlc != len(msg.data):
        raise can.CanOperationError(f"axebot: DLC {msg.dlc} but {len(msg.data)} data bytes; they must agree")


def _let_ctrl_c_end_the_tool() -> None:
    """python-can's tools (``can.logger``, ``can.viewer``, ``can.player``) end on
    KeyboardInterrupt, which Python raises only if SIGINT had its default action when the
    interpreter started: one started in the background by a non-interactive shell, or by a
    supervisor that ignores SIGINT, inherits SIG_IGN and would never end on Ctrl-C or
    ``kill -INT``. A tool that opens an axebot bus ends on SIGINT whatever it inherited."""
    if threading.current_thread() is threading.main_thread() and signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


def _probe(host: str, port: int, run_id: str) -> None:
    """Fail in seconds, not after python-can's 10 s connect loop."""
    try:
        with socket.create_connection((host, port), timeout=CONNECT_TIMEOUT_S):
            pass
    except OSError as err:
        raise can.CanInitializationError(
            f"axebot: run {run_id} lists socketcand at {host}:{port} but it does not answer ({err}); "
            "is the hub still running?") from None
