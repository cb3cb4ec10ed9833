"""The run's outside inputs, logged as they are admitted, so ``axebot replay`` gives them again.

One JSON object per line, in the order they took effect::

    {"t_ns": 1200000000, "cmd": "goal", "goal": [1.0, 2.0, 0.5]}
    {"t_ns": 2500000000, "cmd": "trajectory", "trajectory": {"radius_m": 2.0, ...}}
    {"t_ns": 3000000000, "cmd": "fault", "fault": {"kind": "unplug", "node": "gateway"}}
    {"t_ns": 3500000000, "cmd": "goal", "goal": [0.0, 0.0, 0.0], "robot": 2}
    {"t_ns": 4000000000, "cmd": "can_frame", "can_frame": {"id": 256, "extended": false, "data": "C800..."},
     "via": "socketcand"}

A fleet's robot K >= 2 is named by ``robot``; a line without it is robot 1's. A fault on
a CAN bus other than the network's first names it with ``bus``.

A command is in the form of a ``[[mission]]`` step of the node that takes the network's
outside inputs and is logged once that node accepted it; a CAN fault once the bus took
it; a frame a tool sent (``can_frame``, through socketcand or a ``--vcan`` interface of a
run opened for writing) once the hub admitted it onto the bus, at that instant. The hub
writes the file (an inline run's driver does the same): every outside input enters
through it. What a command means is the node's business, checked by its mission parser
when a replay gives it back.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Callable

from network import run_files
from network.errors import ConfigError, UserError

INPUTS_FILE = run_files.INPUTS


class InputsLog:
    def __init__(self, run_dir: Path) -> None:
        self._file = open(run_dir / INPUTS_FILE, "w")

    def command(self, t_ns: int, kind: str, value: Any, robot: int = 1) -> None:
        self._write({"t_ns": t_ns, "cmd": kind, kind: value, **_robot(robot)})

    def fault(self, t_ns: int, kind: str, params: dict[str, Any], robot: int = 1, bus: str | None = None) -> None:
        shown = {k: v.hex() if isinstance(v, (bytes, bytearray)) else v for k, v in params.items()}
        self._write({"t_ns": t_ns, "cmd": "fault", "fault": {"kind": kind, **shown}, **_robot(robot),
                     **({} if bus is None else {"bus": bus})})

    def can_frame(self, t_ns: int, msg: Any, robot: int = 1, via: str = "socketcand", bus: str | None = None) -> None:
        frame = {"id": msg.arbitration_id, "extended": bool(msg.is_extended_id),
                 "data": bytes(msg.data[: msg.dlc]).hex().upper()}
        self._write({"t_ns": t_ns, "cmd": "can_frame", "can_frame": frame, "via": via, **_robot(robot),
                     **({} if bus is None else {"bus": bus})})

    def _write(self, line: dict[str, Any]) -> None:
        # flushed per line: a kill -9 of the hub must not lose an input already answered
        self._file.write(json.dumps(line, sort_keys=True) + "\n")
        self._file.flush()

    def close(self) -> None:
        self._file.close()


def _robot(robot: int) -> dict[str, int]:
    """A fleet's robot K >= 2 is named on its lines; robot 1 (and a lone robot) is not."""
    return {} if robot == 1 else {"robot": robot}


def as_scenario_steps(inputs: list[dict[str, Any]]) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Logged inputs as ``[[mission]]`` steps and ``[<bus>.faults] injected`` entries (each
    fault naming its ``bus`` when it is not the first; a tool's frame is one of kind
    ``tool_frame``, sent by the bus's tools node at its instant)."""
    mission, faults = [], []
    for line in inputs:
        robot = _robot(line.get("robot", 1))
        if line["cmd"] == "fault":
            faults.append({"at_ns": line["t_ns"], **line["fault"], **robot,
                           **({"bus": line["bus"]} if "bus" in line else {})})
        elif line["cmd"] == "can_frame":
            faults.append({"at_ns": line["t_ns"], "kind": "tool_frame", **line["can_frame"], **robot,
                           **({"bus": line["bus"]} if "bus" in line else {})})
        else:
            mission.append({"at_s": line["t_ns"] / 1e9, line["cmd"]: line[line["cmd"]], **robot})
    return mission, faults


def read_inputs(path: Path, check_step: Callable[[dict[str, Any]], None] | None = None) -> list[dict[str, Any]]:
    """The outside inputs a run logged (above), each checked for its shape, and each
    command by ``check_step`` (the mission parser of the node that took it: it raises a
    ConfigError for a step it would refuse), named by its line; a missing file is an
    empty log."""
    if not path.exists():
        return []
    try:
        lines = path.read_text().splitlines()
    except UnicodeDecodeError:
        raise UserError(f"{path}: not text; expected one JSON object per line") from None
    out = []
    for number, line in enumerate(lines, 1):
        if not line.strip():
            continue
        entry = _input_line(path, number, line)
        if check_step is not None and entry["cmd"] not in BUS_INPUTS:
            try:
                check_step(as_scenario_steps([entry])[0][0])
            except ConfigError as err:
                raise UserError(f"{path} line {number}: {err}") from None
        out.append(entry)
    return out


BUS_INPUTS = ("fault", "can_frame")      # the bus's own inputs; every other command is a node's


def _input_line(path: Path, number: int, line: str) -> dict[str, Any]:
    where = f"{path} line {number}"
    try:
        step = json.loads(line)
    except json.JSONDecodeError as err:
        raise UserError(f"{where}: not JSON ({err.msg})") from None
    if not isinstance(step, dict):
        raise UserError(f"{where}: expected a JSON object with t_ns, cmd and the command")
    t_ns, cmd = step.get("t_ns"), step.get("cmd", "goal")
    if isinstance(t_ns, bool) or not isinstance(t_ns, int) or t_ns < 0:
        raise UserError(f"{where}: t_ns must be a non-negative integer of virtual ns")
    if not isinstance(cmd, str) or not cmd or cmd in ("t_ns", "robot", "bus", "cmd"):
        raise UserError(f"{where}: cmd must name the command (a mission step's kind, or fault), got {cmd!r}")
    if cmd not in step:
        raise UserError(f"{where}: a {cmd!r} line needs its {cmd!r} value")
    if cmd == "fault" and not (isinstance(step["fault"], dict) and isinstance(step["fault"].get("kind"), str)):
        raise UserError(f"{where}: fault must be an object with its kind and parameters")
    if cmd == "can_frame" and not (isinstance(step["can_frame"], dict)
                                   and set(step["can_frame"]) == {"id", "extended", "data"}):
        raise UserError(f"{where}: can_frame must be an object with id, extended and data (hex)")
    robot = step.get("robot", 1)
    if isinstance(robot, bool) or not isinstance(robot, int) or robot < 1:
        raise UserError(f"{where}: robot must be a positive integer (a fleet's robot)")
    bus = step.get("bus")
    if bus is not None and not isinstance(bus, str):
        raise UserError(f"{where}: bus must be the name of a CAN bus")
    return {"t_ns": t_ns, "cmd": cmd, cmd: step[cmd], **_robot(robot), **({} if bus is None else {"bus": bus})}
