"""The run's outside inputs, logged as they are admitted, so ``axebot replay`` gives them again.

One JSON object per line, in the order they took effect::

    {"t_ns": 1200000000, "cmd": "goal", "goal": [1.0, 2.0, 0.5]}
    {"t_ns": 2500000000, "cmd": "trajectory", "trajectory": {"radius_m": 2.0, ...}}
    {"t_ns": 3000000000, "cmd": "fault", "fault": {"kind": "unplug", "node": "mbed"}}
    {"t_ns": 3500000000, "cmd": "goal", "goal": [0.0, 0.0, 0.0], "robot": 2}
    {"t_ns": 4000000000, "cmd": "can_frame", "can_frame": {"id": 256, "extended": false, "data": "C800..."},
     "via": "socketcand"}

A fleet's robot K >= 2 is named by ``robot``; a line without it is robot 1's.

A command (goal, trajectory, stop, gains) is in the form of a ``[[mission]]`` step and is
logged once the NetPC accepted it; a CAN fault once the bus took it; a frame a tool sent
(``can_frame``, through socketcand or a ``--vcan`` interface of a run opened for writing)
once the hub admitted it onto the bus, at that instant. The hub writes the file (an inline
run's driver does the same): every outside input enters through it.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from network.errors import UserError

INPUTS_FILE = "inputs.jsonl"


class InputsLog:
    def __init__(self, run_dir: Path) -> None:
        self._file = open(run_dir / INPUTS_FILE, "w")

    def command(self, t_ns: int, kind: str, value: Any, robot: int = 1) -> None:
        self._write({"t_ns": t_ns, "cmd": kind, kind: value, **_robot(robot)})

    def fault(self, t_ns: int, kind: str, params: dict[str, Any], robot: int = 1) -> None:
        shown = {k: v.hex() if isinstance(v, (bytes, bytearray)) else v for k, v in params.items()}
        self._write({"t_ns": t_ns, "cmd": "fault", "fault": {"kind": kind, **shown}, **_robot(robot)})

    def can_frame(self, t_ns: int, msg: Any, robot: int = 1, via: str = "socketcand") -> None:
        frame = {"id": msg.arbitration_id, "extended": bool(msg.is_extended_id),
                 "data": bytes(msg.data[: msg.dlc]).hex().upper()}
        self._write({"t_ns": t_ns, "cmd": "can_frame", "can_frame": frame, "via": via, **_robot(robot)})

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
    """Logged inputs as ``[[mission]]`` steps and ``[can.faults] injected`` entries (a tool's
    frame is one of kind ``tool_frame``, sent by the bus's tools node at its instant)."""
    mission, faults = [], []
    for line in inputs:
        robot = _robot(line.get("robot", 1))
        if line["cmd"] == "fault":
            faults.append({"at_ns": line["t_ns"], **line["fault"], **robot})
        elif line["cmd"] == "can_frame":
            faults.append({"at_ns": line["t_ns"], "kind": "tool_frame", **line["can_frame"], **robot})
        else:
            mission.append({"at_s": line["t_ns"] / 1e9, line["cmd"]: line[line["cmd"]], **robot})
    return mission, faults


def read_inputs(path: Path) -> list[dict[str, Any]]:
    """The outside inputs a run logged (above), each checked for its
    shape; a missing file is an empty log. What a command means is checked where it is
    used, by the mission parser of the replay."""
    if not path.exists():
        return []
    try:
        lines = path.read_text().splitlines()
    except UnicodeDecodeError:
        raise UserError(f"{path}: not text; expected one JSON object per line") from None
    return [_input_line(path, number, line) for number, line in enumerate(lines, 1) if line.strip()]


INPUT_KINDS = ("goal", "trajectory", "stop", "gains", "fault", "can_frame")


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
    if cmd not in INPUT_KINDS:
        raise UserError(f"{where}: cmd must be one of {', '.join(INPUT_KINDS)}, got {cmd!r}")
    if cmd not in step:
        raise UserError(f"{where}: a {cmd!r} line needs its {cmd!r} value")
    if cmd == "goal" and not (isinstance(step["goal"], list) and len(step["goal"]) == 3 and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in step["goal"])):
        raise UserError(f"{where}: goal must be [x_m, y_m, theta_rad] (three numbers)")
    if cmd == "fault" and not (isinstance(step["fault"], dict) and isinstance(step["fault"].get("kind"), str)):
        raise UserError(f"{where}: fault must be an object with its kind and parameters")
    if cmd == "can_frame" and not (isinstance(step["can_frame"], dict)
                                   and set(step["can_frame"]) == {"id", "extended", "data"}):
        raise UserError(f"{where}: can_frame must be an object with id, extended and data (hex)")
    robot = step.get("robot", 1)
    if isinstance(robot, bool) or not isinstance(robot, int) or robot < 1:
        raise UserError(f"{where}: robot must be a positive integer (a fleet's robot)")
    return {"t_ns": t_ns, "cmd": cmd, cmd: step[cmd], **_robot(robot)}
