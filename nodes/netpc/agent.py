"""The DIL/NetPC 2486: the high-level agent.

It takes goals from the scenario's mission and from ``axebot goal``, sends them to
the mbed over the Ethernet link, and keeps what the robot reports (odometry,
wheel speeds, PSoC and mbed health) for ``axebot status`` and ``telemetry.csv``.
"""

from __future__ import annotations

import json
import logging
import threading
from pathlib import Path
from typing import Any

from network.errors import ConfigError, UserError
from network.ethernet import schema
from network.participant import Participant, run_file
from network.scenario import check_keys, require_number
from network.window import ETH, Envelope
from nodes.netpc.goals import validate_goal
from nodes.netpc.telemetry import TelemetryLog

log = logging.getLogger(__name__)
MISSION_KEYS = ("at_s", "goal")


def parse_mission(scenario: dict[str, Any]) -> list[tuple[int, tuple[float, float, float]]]:
    """``[[mission]]`` entries: ``at_s`` (virtual time) and ``goal = [x, y, theta]``."""
    steps = []
    for i, step in enumerate(scenario.get("mission", [])):
        where = f"mission[{i}]"
        check_keys(step, MISSION_KEYS, where)
        at_s = require_number(step.get("at_s", 0.0), f"{where}.at_s", minimum=0)
        goal = step.get("goal")
        if not isinstance(goal, list) or len(goal) != 3:
            raise ConfigError(f"{where}.goal: expected [x_m, y_m, theta_rad]")
        try:
            steps.append((int(round(at_s * 1e9)), validate_goal(*goal)))
        except UserError as err:
            raise ConfigError(f"{where}: {err}") from None
    return sorted(steps)


class NetpcAgent(Participant):
    role = "netpc"

    def __init__(self, scenario: dict[str, Any], run_dir: Path) -> None:
        self.mission = parse_mission(scenario)
        self.telemetry = TelemetryLog(run_file(run_dir, "telemetry.csv"))
        self._inputs = open(run_file(run_dir, "inputs.jsonl"), "w")
        self._queued: list[tuple[float, float, float]] = []
        self._lock = threading.Lock()
        self._seq = 0
        self.t_ns = 0
        self.rejected = 0
        self.latest: dict[str, Any] = {"odometry": None, "wheel_speeds": None, "psoc_status": None,
                                       "mbed_heartbeat": None}
        self.last_seen_ns: dict[str, int] = {}
        self.goal: tuple[float, float, float] | None = None

    def external_input(self, request: dict[str, Any]) -> dict[str, Any]:
        if request.get("cmd") != "goal":
            raise ValueError(f"unknown command {request.get('cmd')!r}")
        try:
            goal = validate_goal(request.get("x_m"), request.get("y_m"), request.get("theta_rad"))
        except UserError as err:
            raise ValueError(str(err)) from None
        self._queued.append(goal)
        self._inputs.write(json.dumps({"t_ns": self.t_ns, "cmd": "goal", "goal": goal}) + "\n")
        self._inputs.flush()
        return {"goal": goal}

    def advance(self, t_start_ns: int, t_end_ns: int, inbox: list[Envelope]) -> list[Envelope]:
        out: list[Envelope] = []
        while self.mission and self.mission[0][0] < t_end_ns:
            at_ns, goal = self.mission.pop(0)
            out.append(self._goal_message(max(at_ns, t_start_ns), goal))
        for goal in self._queued:
            out.append(self._goal_message(t_start_ns, goal))
        self._queued.clear()
        for env in inbox:
            self._receive(env)
        self.t_ns = t_end_ns
        return out

    def _goal_message(self, t_ns: int, goal: tuple[float, float, float]) -> Envelope:
        self._seq += 1
        self.goal = goal
        x, y, theta = goal
        data = schema.encode("goal", x_m=x, y_m=y, theta_rad=theta, seq=self._seq)
        return Envelope(t_ns, ETH, ["netpc", "mbed", data])

    def _receive(self, env: Envelope) -> None:
        try:
            msg = schema.decode(env.payload[2])
        except schema.SchemaError as err:
            self.rejected += 1
            log.warning("t=%d ns: dropped Ethernet message: %s", env.t_ns, err)
            return
        kind = msg["type"]
        with self._lock:
            self.latest[kind] = msg
            self.last_seen_ns["psoc" if kind != "mbed_heartbeat" else "mbed"] = env.t_ns
        if kind == "odometry":
            self.telemetry.odometry(env.t_ns, msg)
        elif kind == "wheel_speeds":
            self.telemetry.wheels = tuple(msg["wheel_radps"])

    def status(self) -> dict[str, Any]:
        with self._lock:
            latest = dict(self.latest)
            seen = dict(self.last_seen_ns)
        odo = latest["odometry"]
        return {
            "t_virtual_s": self.t_ns / 1e9,
            "goal": None if self.goal is None else dict(zip(("x_m", "y_m", "theta_rad"), self.goal)),
            "goals_sent": self._seq,
            "odometry": None if odo is None else {k: odo[k] for k in ("x_m", "y_m", "theta_rad")},
            "wheel_speeds_radps": None if latest["wheel_speeds"] is None else latest["wheel_speeds"]["wheel_radps"],
            "psoc": None if latest["psoc_status"] is None else latest["psoc_status"]["signals"],
            "mbed": None if latest["mbed_heartbeat"] is None else
            {k: v for k, v in latest["mbed_heartbeat"].items() if k not in ("v", "type")},
            "last_seen_s": {k: v / 1e9 for k, v in seen.items()},
            "ethernet_rejected": self.rejected,
        }

    def close(self) -> None:
        self.telemetry.close()
        self._inputs.close()
