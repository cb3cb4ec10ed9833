"""Node type ``diffbot-host``: the diffbot's host computer, on the CAN bus with the motor board.

It takes goals (the scenario's ``[[mission]]`` steps ``at_s = ..., goal = [x, y, theta]``
and ``axebot goal X Y THETA``), and every ``control_period_ms`` runs a go-to-goal
controller on the latest Odometry frame and sends the WheelSetpoint frame (which also
keeps the motor board's CAN watchdog quiet). Goals and the reported odometry are in the
world frame: the board's odometry starts at the origin, the robot at its start pose.

The controller is the point-stabilisation law of Astolfi, in polar coordinates, as given
by Siegwart, Nourbakhsh & Scaramuzza, *Introduction to Autonomous Mobile Robots*, 2nd ed.
(MIT Press, 2011), §3.6.2.4 "Kinematic position control"::

    rho   = |goal - p|
    alpha = -theta + atan2(dy, dx)
    beta  = -theta - alpha + theta_goal
    v = k_rho rho,    omega = k_alpha alpha + k_beta beta

locally exponentially stable for k_rho > 0, k_beta < 0, k_alpha - k_rho > 0 (the book's
example gains are k_rho = 3, k_alpha = 8, k_beta = -1.5). A goal behind the robot
(|alpha| > pi/2 when it is given) is approached backwards: the same law with the heading
and the goal's heading turned by pi and v negated, as the book describes. The command is
scaled down as a whole (v and omega together, so the path keeps its curvature) until both
wheels are within ``max_wheel_radps``. Within ``position_tolerance_m`` and
``heading_tolerance_rad`` of the goal the robot stops (the law's alpha is undefined at
rho = 0); inside the position tolerance with the heading off, it turns on the spot
(omega = k_turn times the heading error), and it corrects again once it is off by twice
either tolerance.

It writes ``telemetry.csv`` (the odometry it received, world frame) into its robot's folder.
"""

from __future__ import annotations

import csv
import math
from collections import deque
from pathlib import Path
from typing import Any

import can

from network.can.dbc import FrameError
from network.can.node_bus import WindowCanBus
from network.errors import ConfigError
from network.participant import Participant, RecordFile, run_file
from network.scenario import check_keys, require_number
from network.window import CAN, INPUT, NEVER_NS, Envelope, Step
from nodes.diffbot.frames import CODEC, MODES, clamp_signal
from plant.diffbot.model import diffbot_table, numbers
from network import run_files

HOST_KEYS = ("control_period_ms", "k_rho", "k_alpha", "k_beta", "k_turn", "max_wheel_radps", "position_tolerance_m",
             "heading_tolerance_rad", "wheel_radius", "track_width")
MISSION_KEYS = ("at_s", "goal", "robot")          # robot: network.fleet checks it
GOAL_FIELDS = ("x_m", "y_m", "theta_rad")
GOAL_LIMIT_M = 100.0
TELEMETRY_COLUMNS = ("t_ns", "odom_x_m", "odom_y_m", "odom_theta_rad", "left_radps", "right_radps")


def host_settings(scenario: dict[str, Any]) -> dict[str, float]:
    out = {k: float(v) for k, v in numbers(diffbot_table(scenario, "host", HOST_KEYS), "diffbot.host", HOST_KEYS,
                                           signed=("k_beta",),
                                           positive=tuple(k for k in HOST_KEYS if k != "k_beta")).items()}
    if not (out["k_beta"] < 0 and out["k_alpha"] > out["k_rho"]):
        raise ConfigError("diffbot.host: the law is stable for k_rho > 0, k_beta < 0 and k_alpha > k_rho "
                          f"(given k_rho={out['k_rho']:g}, k_alpha={out['k_alpha']:g}, k_beta={out['k_beta']:g})")
    if out["control_period_ms"] != int(out["control_period_ms"]):
        raise ConfigError("diffbot.host.control_period_ms: a whole number of milliseconds")
    return out


def parse_goal(goal: Any, where: str) -> tuple[float, float, float]:
    if not isinstance(goal, (list, tuple)) or len(goal) != 3:
        raise ConfigError(f"{where}.goal: expected [x_m, y_m, theta_rad]")
    x, y, theta = (float(require_number(v, f"{where}.goal[{i}]", minimum=-GOAL_LIMIT_M, maximum=GOAL_LIMIT_M))
                   for i, v in enumerate(goal))
    return x, y, theta


def parse_mission(scenario: dict[str, Any]) -> list[tuple[int, tuple[float, float, float]]]:
    """``[[mission]]`` goals at virtual time ``at_s``, in time order."""
    mission = scenario.get("mission", [])
    if not isinstance(mission, list):
        raise ConfigError("mission: expected an array of tables ([[mission]] steps)")
    steps = []
    for i, step in enumerate(mission):
        where = f"mission[{i}]"
        if not isinstance(step, dict):
            raise ConfigError(f"{where}: expected a table (at_s and goal)")
        check_keys(step, MISSION_KEYS, where)
        if "goal" not in step:
            raise ConfigError(f"{where}: a diffbot mission step gives a goal = [x_m, y_m, theta_rad]")
        at_ns = int(round(require_number(step.get("at_s", 0.0), f"{where}.at_s", minimum=0) * 1e9))
        steps.append((at_ns, parse_goal(step["goal"], where)))
    return sorted(steps, key=lambda s: s[0])


def wrap(angle: float) -> float:
    return math.remainder(angle, 2 * math.pi)


def go_to_goal(pose: tuple[float, float, float], goal: tuple[float, float, float], backwards: bool,
               gains: dict[str, float]) -> tuple[float, float]:
    """(v, omega) of the polar point-stabilisation law (module doc) for ``pose`` and ``goal``."""
    x, y, theta = pose
    gx, gy, gtheta = goal
    if backwards:
        theta, gtheta = theta + math.pi, gtheta + math.pi
    dx, dy = gx - x, gy - y
    rho = math.hypot(dx, dy)
    alpha = wrap(math.atan2(dy, dx) - theta)
    beta = wrap(-theta - alpha + gtheta)
    v = gains["k_rho"] * rho
    omega = gains["k_alpha"] * alpha + gains["k_beta"] * beta
    return (-v if backwards else v), omega


class DiffbotHost(Participant):
    """The diffbot's host computer (see the module doc)."""

    role = "host"
    scenario_sections = ("diffbot",)

    @classmethod
    def check_scenario(cls, scenario: dict[str, Any]) -> None:
        parse_mission(scenario)
        if "diffbot" in scenario:        # a replay's check sees a lone mission step
            host_settings(scenario)

    def __init__(self, scenario: dict[str, Any], run_dir: Path | None) -> None:
        self.cfg = host_settings(scenario)
        self.mission = parse_mission(scenario)
        robot = scenario.get("robot") if isinstance(scenario.get("robot"), dict) else {}
        self.start = tuple(float(v) for v in robot.get("start", (0.0, 0.0, 0.0)))
        self.period_ns = int(self.cfg["control_period_ms"]) * 1_000_000
        self.now_ns = 0
        self.bus = WindowCanBus("can0", clock=lambda: self.now_ns)
        self._inbox: deque[Envelope] = deque()
        self._out: list[Envelope] = []
        self._next_control_ns = 0
        self.goal: tuple[float, float, float] | None = None
        self.backwards = False
        self.reached = False
        self.odometry: tuple[float, float, float] | None = None     # world frame, theta unwrapped
        self.wheels: list[float] | None = None
        self.board: dict[str, Any] | None = None
        self.last_seen_ns: int | None = None
        self.setpoint = (0.0, 0.0)
        self.seq = 0
        self.can_rejected = 0
        self.goals_taken = 0
        if run_dir is not None:
            self._telemetry = RecordFile(run_file(run_dir, run_files.TELEMETRY))
            self._csv = csv.writer(self._telemetry.file, lineterminator="\n")
            self._csv.writerow(TELEMETRY_COLUMNS)
        else:
            self._telemetry = None

    # ------------------------------------------------------------------ inputs
    def external_input(self, t_ns: int, request: dict[str, Any]) -> dict[str, Any]:
        """``axebot goal``'s ``{"cmd": "goal", "x_m", "y_m", "theta_rad"}`` (or ``"goal": [x, y,
        theta]``, the mission-step form), taken at ``t_ns``; the answer carries the goal in
        the mission-step form, which the hub logs for ``axebot replay``."""
        if not isinstance(request, dict) or request.get("cmd") != "goal":
            raise ValueError(f"unknown command {request.get('cmd') if isinstance(request, dict) else request!r}; "
                             "known: goal")
        value = request.get("goal", [request.get(k) for k in GOAL_FIELDS])
        try:
            goal = parse_goal(value, "goal")
        except ConfigError as err:
            raise ValueError(str(err)) from None
        self._set_goal(goal)
        return {"cmd": "goal", "goal": list(goal)}

    def _set_goal(self, goal: tuple[float, float, float]) -> None:
        self.goal = goal
        self.goals_taken += 1
        self.reached = False
        x, y, theta = self._pose()
        bearing = math.atan2(goal[1] - y, goal[0] - x)
        self.backwards = math.hypot(goal[0] - x, goal[1] - y) > self.cfg["position_tolerance_m"] and \
            abs(wrap(bearing - theta)) > math.pi / 2

    def _pose(self) -> tuple[float, float, float]:
        return self.start if self.odometry is None else self.odometry

    # ------------------------------------------------------------------ the participant
    def advance(self, t_start_ns: int, t_end_ns: int, inbox: list[Envelope]) -> Step:
        """Mission steps, control instants and deliveries in time order (mission, then
        control, then messages at a tie); the window ends after the instant of a send."""
        self._inbox.extend(inbox)
        stop = t_end_ns
        while True:
            t_mission = self.mission[0][0] if self.mission else NEVER_NS
            t_message = self._inbox[0].t_ns if self._inbox else NEVER_NS
            t_ns = min(t_mission, self._next_control_ns, t_message)
            if t_ns >= stop:
                break
            self.now_ns = t_ns
            if t_mission == t_ns:
                self._set_goal(self.mission.pop(0)[1])
            elif self._next_control_ns == t_ns:
                self._next_control_ns += self.period_ns
                self._control()
            else:
                self._receive(self._inbox.popleft())
            if self._out or self.bus.has_outbox():
                stop = min(stop, t_ns + 1)
        self.now_ns = stop
        out, self._out = self._out, []
        t_mission = self.mission[0][0] if self.mission else NEVER_NS
        return Step(out + self.bus.take_outbox(), stop, min(t_mission, self._next_control_ns,
                                                             self._inbox[0].t_ns if self._inbox else NEVER_NS))

    def _control(self) -> None:
        left = right = 0.0
        if self.goal is not None and self.odometry is not None:
            v, omega = self._command(self.odometry, self.goal)
            half, r = self.cfg["track_width"] / 2, self.cfg["wheel_radius"]
            left, right = (v - half * omega) / r, (v + half * omega) / r
            top = max(abs(left), abs(right))
            if top > self.cfg["max_wheel_radps"]:
                left, right = (w * self.cfg["max_wheel_radps"] / top for w in (left, right))
        self.setpoint = (left, right)
        self.seq = (self.seq + 1) % 256
        self.bus.send(CODEC.encode("WheelSetpoint", {"left": clamp_signal("WheelSetpoint", "left", left),
                                                     "right": clamp_signal("WheelSetpoint", "right", right),
                                                     "seq": self.seq}, timestamp=self.now_ns / 1e9))

    def _command(self, pose: tuple[float, float, float], goal: tuple[float, float, float]) -> tuple[float, float]:
        cfg = self.cfg
        distance = math.hypot(goal[0] - pose[0], goal[1] - pose[1])
        heading_error = wrap(goal[2] - pose[2])
        near = distance < cfg["position_tolerance_m"]
        if near and abs(heading_error) < cfg["heading_tolerance_rad"]:
            self.reached = True
        elif distance > 2 * cfg["position_tolerance_m"] or abs(heading_error) > 2 * cfg["heading_tolerance_rad"]:
            self.reached = False                     # pushed off, or coasted past the heading: correct again
        if self.reached:
            return 0.0, 0.0
        if near:                                     # alpha is undefined at the goal: turn on the spot
            return 0.0, cfg["k_turn"] * heading_error
        return go_to_goal(pose, goal, self.backwards, cfg)

    def _receive(self, env: Envelope) -> None:
        if env.kind == INPUT:
            self._out.append(self.answer_input(env))
            return
        if env.kind != CAN:
            self.malformed.drop("envelope", env.t_ns, f"a {env.kind} envelope the host has no input for")
            return
        self.bus.deliver(env.t_ns, env.payload)
        frame: can.Message = self.bus.recv(timeout=0)
        try:
            name, signals = CODEC.decode(frame)
        except FrameError as err:
            self.can_rejected += 1
            self.malformed.drop("can_frame", env.t_ns, str(err))
            return
        self.last_seen_ns = env.t_ns
        if name == "Odometry":
            self._odometry(env.t_ns, (signals["x"], signals["y"], signals["theta"]))
        elif name == "WheelSpeeds":
            self.wheels = [float(signals["left"]), float(signals["right"])]
        elif name == "MotorStatus":
            self.board = {"mode": MODES[int(signals["mode"])] if int(signals["mode"]) < len(MODES) else "?",
                          "watchdog_trips": int(signals["watchdog_trips"]),
                          "setpoints": int(signals["setpoints"]), "rx_overruns": int(signals["rx_overruns"])}

    def _odometry(self, t_ns: int, odo: tuple[float, float, float]) -> None:
        """The board's pose (odometry frame, theta wrapped) in the world frame, theta unwrapped."""
        sx, sy, stheta = self.start
        x, y, theta = odo
        world = (sx + x * math.cos(stheta) - y * math.sin(stheta), sy + x * math.sin(stheta) + y * math.cos(stheta),
                 stheta + theta)
        if self.odometry is not None:
            world = (*world[:2], self.odometry[2] + wrap(world[2] - self.odometry[2]))
        self.odometry = world
        if self._telemetry is not None:
            left, right = self.wheels or (0.0, 0.0)
            self._csv.writerow((t_ns, *(f"{v:.4f}" for v in world), f"{left:.3f}", f"{right:.3f}"))
            self._telemetry.written(t_ns)

    def status(self) -> dict[str, Any]:
        odo, goal = self.odometry, self.goal
        pose = None if odo is None else dict(zip(GOAL_FIELDS, odo))
        summary = "no goal yet" if goal is None else \
            f"goal ({goal[0]:g}, {goal[1]:g}, {goal[2]:g}) {'reached' if self.reached else 'under way'}" + \
            (", backwards" if self.backwards and not self.reached else "")
        return {"t_virtual_s": self.now_ns / 1e9, "odometry": pose,
                "goal": None if goal is None else dict(zip(GOAL_FIELDS, goal)), "reached": self.reached,
                "goals_taken": self.goals_taken, "setpoints_radps": list(self.setpoint), "wheel_radps": self.wheels,
                "board": self.board, "last_seen_s": None if self.last_seen_ns is None else self.last_seen_ns / 1e9,
                "can_rejected": self.can_rejected, "summary": summary}

    def close(self) -> None:
        self.bus.shutdown()
        if self._telemetry is not None:
            self._telemetry.close()
