"""python-can interface ``axebot``: attach any python-can tool to the live emulated bus.

Registered under the ``can.interface`` entry point (pyproject.toml), so while
``axebot up`` runs these work with no other set-up::

    python -m can.logger -i axebot -f bus.log
    python -m can.viewer -i axebot
    cantools monitor nodes/contract/axebot.dbc -i axebot

``channel`` picks the run: ``None`` (default) is the newest live run under
``runs/`` (or ``$AXEBOT_RUNS_ROOT``, or the project's own ``runs/``); a run directory
path or a run id picks another one.  The bus reads ``run.json``'s
``"socketcand": {"host", "port", "channel"}`` and speaks socketcand to the hub
through python-can's own ``SocketCanDaemonBus`` (BusABC contract, python-can 4.x
``can/bus.py``): frames carry the stamps of the run's can.log (its ``[run] epoch_s``
plus the virtual time).  What socketcand cannot say (RTR, bus state) is not available
here.
"""

from __future__ import annotations

import logging
import os
import signal
import socket
import threading
from pathlib import Path
from typing import Any

import can
from can.interfaces.socketcand import SocketCanDaemonBus

from network import runs
from network.can.socketcand import require_loopback
from network.errors import UserError

# python-can's socketcand client warns once per TCP chunk boundary under load
logging.getLogger("can.interfaces.socketcand.socketcand").setLevel(logging.ERROR)

PROJECT_RUNS = Path(__file__).resolve().parents[2] / "runs"
CONNECT_TIMEOUT_S = 2.0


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
            self._inner = SocketCanDaemonBus(channel=bus_channel, host=host, port=port)
        except (can.CanError, OSError, TimeoutError) as err:
            raise can.CanInitializationError(f"axebot: run {info.run_id}: socketcand handshake failed: {err}") from None
        self.run = info
        self.channel_info = f"axebot run {info.run_id} (socketcand {host}:{port} {bus_channel})"
        self._can_protocol = can.CanProtocol.CAN_20
        super().__init__(channel=channel if channel is not None else info.run_id, can_filters=can_filters, **kwargs)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Queue a frame as node "tools" at the hub's next window (RTR is not expressible)."""
        check_sendable(msg)
        try:
            self._inner.send(msg, timeout)
        except OSError as err:
            raise can.CanOperationError(f"axebot: send failed: {err}") from err

    def _recv_internal(self, timeout: float | None):
        msg, _ = self._inner._recv_internal(timeout)
        return msg, False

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
