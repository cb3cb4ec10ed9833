"""The DIL/NetPC 2486: the high-level agent.

It takes goals from the scenario's mission and from ``axebot goal``, sends them to
the mbed over the Ethernet link, and keeps what the robot reports (odometry,
wheel speeds, PSoC and mbed health) for ``axebot status`` and ``telemetry.csv``.

Goals come and odometry goes in the world frame; the PSoC has its own odometry frame,
which is the world's only for a robot placed at the origin (nodes/netpc/frames.py). With
``[fleet.avoidance]`` enabled, a goal is steered for (nodes/netpc/avoidance.py) rather
than sent as it is.
"""

from __future__ import annotations

from collections import deque
from pathlib import Path
from typing import Any

from nodes.contract import can_frames
from nodes.contract.can_frames import signal_range, value_names
from network.errors import ConfigError, UserError
from nodes.contract import ethernet as schema
from network.participant import Participant, run_file
from network.scenario import check_keys, require_number
from network.window import ETH, INPUT, NEVER_NS, Envelope, Step
from nodes.netpc.avoidance import Avoidance, read_params
from nodes.netpc.frames import OdometryFrame, start_pose
from nodes.netpc.goals import validate_goal
from nodes.netpc.telemetry import TelemetryLog
from nodes.psoc.config import command_ranges
from nodes.psoc.control.safety import range_violation
from network import run_files

TASK_NAMES = value_names("TaskStats", "task")
MISSION_KEYS = ("at_s", "goal", "trajectory", "stop", "gains", "robot")  # robot: network.fleet checks it
# the mission keys and the TrajectoryCircle signals (and so the DBC ranges) they are sent as
TRAJECTORY_SIGNALS = {"radius_m": "radius", "omega_radps": "omega", "theta_rad": "theta"}
TRAJECTORY_KEYS = tuple(TRAJECTORY_SIGNALS)
# the most a SetGains frame can carry; the PSoC's own, narrower envelope is psoc.limits
GAIN_LIMITS = {k: signal_range("SetGains", k)[1] for k in ("kp", "ki", "wheel_kp", "wheel_ki")}
GOAL_FIELDS = ("x_m", "y_m", "theta_rad")
# the CAN frame each command becomes at the mbed, and the signal each field is sent as
COMMAND_FRAMES = {"goal": ("GoalPose", {"x_m": "x", "y_m": "y", "theta_rad": "theta"}),
                  "trajectory": ("TrajectoryCircle", TRAJECTORY_SIGNALS),
                  "gains": ("SetGains", {k: k for k in GAIN_LIMITS})}
# The §6.2 circle is centred on the odometry origin and starts at phase 0 there; the
# TrajectoryCircle frame has no centre and no phase, so a world-frame circle cannot be
# moved into the odometry frame of a robot placed anywhere but the origin.
TRAJECTORY_OFF_ORIGIN = ("a trajectory circle is centred on the robot's odometry origin (the TrajectoryCircle "
                         "frame has no centre or phase), so it is refused for a robot not started at the "
                         "world origin: robot.start is {start}")


COMMAND_KINDS = ("goal", "trajectory", "stop", "gains")


def parse_mission(scenario: dict[str, Any]) -> list[tuple[int, str, dict[str, Any]]]:
    """``[[mission]]`` steps at virtual time ``at_s``, each one command (:func:`parse_command`)."""
    steps = []
    mission = scenario.get("mission", [])
    if not isinstance(mission, list):
        raise ConfigError("mission: expected an array of tables ([[mission]] steps)")
    for i, step in enumerate(mission):
        where = f"mission[{i}]"
        if not isinstance(step, dict):
            raise ConfigError(f"{where}: expected a table (at_s and one of goal, trajectory, stop, gains)")
        check_keys(step, MISSION_KEYS, where)
        if "robot" in step:      # which robot of a fleet: network.fleet.check bounds it by the count
            require_number(step["robot"], f"{where}.robot", integer=True, minimum=1)
        at_ns = int(round(require_number(step.get("at_s", 0.0), f"{where}.at_s", minimum=0) * 1e9))
        steps.append((at_ns, *parse_command({k: v for k, v in step.items() if k not in ("at_s", "robot")}, where)))
    return sorted(steps, key=lambda s: s[0])


def parse_command(step: dict[str, Any], where: str) -> tuple[str, dict[str, Any]]:
    """One command, as a mission step writes it: ``goal = [x, y, theta]``,
    ``trajectory = {radius_m, omega_radps, theta_rad}`` (the §6.2 circle), ``stop = true``
    or ``gains = {kp, ki, wheel_kp, wheel_ki}`` (K_P = kp·I, K_I = ki·I and the wheel PI).
    The same form comes from a mission, a live input and the inputs log of a replay."""
    kinds = [k for k in COMMAND_KINDS if k in step]
    if len(kinds) != 1 or len(step) != 1:
        raise ConfigError(f"{where}: give exactly one of goal, trajectory, stop, gains")
    if "goal" in step:
        goal = step["goal"]
        if not isinstance(goal, (list, tuple)) or len(goal) != 3:
            raise ConfigError(f"{where}.goal: expected [x_m, y_m, theta_rad]")
        try:
            x, y, theta = validate_goal(*goal)
        except UserError as err:
            raise ConfigError(f"{where}: {err}") from None
        return "goal", {"x_m": x, "y_m": y, "theta_rad": theta}
    if "trajectory" in step:
        traj = step["trajectory"]
        if not isinstance(traj, dict):
            raise ConfigError(f"{where}.trajectory: expected a table {{radius_m, omega_radps, theta_rad}}")
        check_keys(traj, TRAJECTORY_KEYS, f"{where}.trajectory")
        fields = {}
        for key, signal in TRAJECTORY_SIGNALS.items():
            low, high = signal_range("TrajectoryCircle", signal)
            fields[key] = float(require_number(traj.get(key, 0.0 if key == "theta_rad" else None),
                                               f"{where}.trajectory.{key}", minimum=low, maximum=high))
        return "trajectory", fields
    if "gains" in step:
        gains = step["gains"]
        if not isinstance(gains, dict):
            raise ConfigError(f"{where}.gains: expected a table {{kp, ki, wheel_kp, wheel_ki}}")
        check_keys(gains, tuple(GAIN_LIMITS), f"{where}.gains")
        missing = sorted(set(GAIN_LIMITS) - set(gains))
        if missing:
            raise ConfigError(f"{where}.gains: missing {', '.join(missing)}")
        return "gains", {k: float(require_number(gains[k], f"{where}.gains.{k}", minimum=0, maximum=top))
                         for k, top in GAIN_LIMITS.items()}
    if step["stop"] is not True:
        raise ConfigError(f"{where}.stop: expected true")
    return "stop", {}


def limits_violation(ranges: dict[str, tuple[float, float]], kind: str, fields: dict[str, Any]) -> str | None:
    """Why the PSoC would refuse this command under its ``[psoc.limits]`` ``ranges``, or None:
    the frame it becomes, decoded as the PSoC decodes it (the DBC's resolution), under the
    PSoC's own check, so an answer ``ok`` is one the PSoC then follows."""
    if kind not in COMMAND_FRAMES:
        return None
    frame, signals = COMMAND_FRAMES[kind]
    message = can_frames.encode(frame, {signal: fields[key] for key, signal in signals.items()})
    return range_violation(ranges, frame, can_frames.decode(message)[1])


def command_value(kind: str, fields: dict[str, Any]) -> Any:
    """The mission-step form of a parsed command (what :func:`parse_command` reads back)."""
    if kind == "goal":
        return [fields["x_m"], fields["y_m"], fields["theta_rad"]]
    return True if kind == "stop" else dict(fields)


class NetpcAgent(Participant):
    """Node type ``axebot-netpc``: the DIL/NetPC 2486, the agent that takes goals."""

    role = "netpc"
    fleet_keys = ("avoidance",)

    @classmethod
    def validate_goal(cls, x_m: Any, y_m: Any, theta_rad: Any) -> tuple[float, float, float]:
        """What the GoalPose frame carries (the DBC's ranges)."""
        return validate_goal(x_m, y_m, theta_rad)

    @classmethod
    def check_scenario(cls, scenario: dict[str, Any]) -> None:
        """The mission (gains and circles within the PSoC's [psoc.limits]; a goal is checked
        in the robot's own odometry frame, by the node) and the avoidance's [fleet.avoidance] keys."""
        mission = parse_mission(scenario)
        if "psoc" in scenario:
            ranges = command_ranges(scenario)
            for _, kind, fields in mission:
                reason = None if kind == "goal" else limits_violation(ranges, kind, fields)
                if reason is not None:
                    raise ConfigError(f"mission: the PSoC would refuse this {kind}: {reason}")
        read_params(scenario)

    def __init__(self, scenario: dict[str, Any], run_dir: Path) -> None:
        self.mission = parse_mission(scenario)
        self.frame = OdometryFrame(start_pose(scenario))
        # the PSoC's own envelope, from where the PSoC reads it (a network without a PSoC: the DBC's)
        self.limits = command_ranges(scenario) if "psoc" in scenario else None
        self._check_mission_frame()
        params = read_params(scenario)
        self.avoidance = Avoidance(params, scenario) if params.enabled else None
        self.telemetry = TelemetryLog(run_file(run_dir, run_files.TELEMETRY))
        self._inbox: deque[Envelope] = deque()     # delivered, not reached yet
        self._out: list[Envelope] = []
        self._seq = 0
        self.t_ns = 0
        self.rejected = 0
        self.latest: dict[str, Any] = {kind: None for kind in schema.SCHEMAS}
        self.last_seen_ns: dict[str, int] = {}
        self.task_stats: dict[int, dict[str, Any]] = {}
        self.goal: tuple[float, float, float] | None = None
        self.last_command: dict[str, Any] | None = None

    def external_input(self, t_ns: int, request: dict[str, Any]) -> dict[str, Any]:
        """A live command, admitted by the hub at ``t_ns`` and sent at once: ``{"cmd": kind,
        kind: value}`` in the mission-step form (``axebot goal`` sends ``{"cmd": "goal", "x_m",
        "y_m", "theta_rad"}``). The answer carries the command in that form, which the hub
        logs for ``axebot replay``."""
        if not isinstance(request, dict) or request.get("cmd") not in COMMAND_KINDS:
            raise ValueError(f"unknown command {request.get('cmd') if isinstance(request, dict) else request!r}; "
                             f"known: {', '.join(COMMAND_KINDS)}")
        kind = request["cmd"]
        if kind == "goal" and "goal" not in request:
            request = {"cmd": "goal", "goal": [request.get("x_m"), request.get("y_m"), request.get("theta_rad")]}
        try:
            kind, fields = parse_command({k: v for k, v in request.items() if k != "cmd"}, kind)
        except ConfigError as err:
            raise ValueError(str(err)) from None
        self._check_limits(kind, fields)       # a ValueError before anything is sent
        self._user_command(t_ns, kind, fields)
        return {"cmd": kind, kind: command_value(kind, fields)}

    def advance(self, t_start_ns: int, t_end_ns: int, inbox: list[Envelope]) -> Step:
        """Mission steps and inbox messages in time order (a mission step first at a tie);
        the window ends after the instant of the first command sent."""
        self._inbox.extend(inbox)
        stop = t_end_ns
        while True:
            t_mission = self.mission[0][0] if self.mission else NEVER_NS
            t_message = self._inbox[0].t_ns if self._inbox else NEVER_NS
            t_ns = min(t_mission, t_message)
            if t_ns >= stop:
                break
            sent = len(self._out)
            if t_mission <= t_message:
                _, kind, fields = self.mission.pop(0)
                self._user_command(t_ns, kind, fields)
            else:
                self._receive(self._inbox.popleft())
            if any(env.kind == ETH for env in self._out[sent:]):
                stop = min(stop, t_ns + 1)
        self.t_ns = stop
        out, self._out = self._out, []
        return Step(out, stop, min(t_mission, t_message))

    def _check_mission_frame(self) -> None:
        """A mission this robot's odometry frame cannot carry is refused before the run."""
        for _, kind, fields in self.mission:
            if kind == "trajectory" and not self.frame.identity:
                raise ConfigError("mission: " + TRAJECTORY_OFF_ORIGIN.format(start=list(self.frame.start)))
            try:
                self._check_limits(kind, fields)
            except ValueError as err:
                where = "" if kind != "goal" or self.frame.identity else (
                    f" (a goal is sent in the odometry frame of a robot that starts at {list(self.frame.start)})")
                raise ConfigError(f"mission: {err}{where}") from None

    def _check_limits(self, kind: str, fields: dict[str, Any]) -> None:
        """A command the PSoC would refuse is a ValueError here, before it is sent."""
        if kind == "goal":
            fields = self._odometry_goal(fields)
        reason = None if self.limits is None else limits_violation(self.limits, kind, fields)
        if reason is not None:
            raise ValueError(f"the PSoC would refuse this {kind}: {reason}")

    def _odometry_goal(self, fields: dict[str, Any]) -> dict[str, Any]:
        """A world-frame goal in the PSoC's odometry frame, if a GoalPose can carry it."""
        if self.frame.identity:
            return fields
        odo = self.frame.to_odometry(tuple(fields[k] for k in GOAL_FIELDS))
        try:
            return dict(zip(GOAL_FIELDS, validate_goal(*odo)))
        except UserError as err:
            raise ValueError(f"in robot {list(self.frame.start)}'s odometry frame, {err}") from None

    def _user_command(self, t_ns: int, kind: str, fields: dict[str, Any]) -> None:
        """A mission step or a live command (world frame): the user's goal is kept for
        status; with avoidance on, what is sent for it is the rule's target."""
        if kind == "trajectory" and not self.frame.identity:
            raise ValueError(TRAJECTORY_OFF_ORIGIN.format(start=list(self.frame.start)))
        if kind == "goal":
            self.goal = tuple(fields[k] for k in GOAL_FIELDS)
            if self.avoidance is not None:
                fields = dict(zip(GOAL_FIELDS, self.avoidance.goal(t_ns, self.goal, self._world_pose())))
        elif kind != "gains" and self.avoidance is not None:
            self.avoidance.clear()
        self._out.append(self._command(t_ns, kind, fields))

    def _world_pose(self) -> tuple[float, float, float]:
        odo = self.latest["odometry"]
        return self.frame.start if odo is None else tuple(odo[k] for k in GOAL_FIELDS)

    def _steer(self, t_ns: int, target: tuple[float, float, float] | None) -> None:
        """The avoidance's new target, if any, sent as a goal."""
        if target is not None:
            self._out.append(self._command(t_ns, "goal", dict(zip(GOAL_FIELDS, target))))

    def _command(self, t_ns: int, kind: str, fields: dict[str, Any]) -> Envelope:
        """Every message the agent sends, world frame in, odometry frame out."""
        if kind == "goal":
            fields = self._odometry_goal(fields)
        self._seq += 1
        self.last_command = {"type": kind, **fields}
        data = schema.encode(kind, seq=self._seq, **fields)
        return Envelope(t_ns, ETH, ["netpc", "mbed", data])

    def _receive(self, env: Envelope) -> None:
        if env.kind == INPUT:
            self._out.append(self.answer_input(env))
            return
        try:
            msg = schema.decode(env.payload[2])
        except schema.SchemaError as err:
            self.rejected += 1
            self.malformed.drop("ethernet", env.t_ns, f"Ethernet message: {err}")
            return
        kind = msg["type"]
        if kind == "odometry" and not self.frame.identity:
            msg = {**msg, **dict(zip(GOAL_FIELDS, self.frame.to_world(tuple(msg[k] for k in GOAL_FIELDS))))}
        self.latest[kind] = msg
        self.last_seen_ns["psoc" if kind != "mbed_heartbeat" else "mbed"] = env.t_ns
        if kind == "odometry":
            self.telemetry.odometry(env.t_ns, msg)
            if self.avoidance is not None:
                self._steer(env.t_ns, self.avoidance.odometry(env.t_ns, self._world_pose()))
        elif kind == "ranges" and self.avoidance is not None:
            self._steer(env.t_ns, self.avoidance.ranges(env.t_ns, msg["raw"]))
        elif kind == "wheel_speeds":
            self.telemetry.wheels = tuple(msg["wheel_radps"])
        elif kind == "task_stats":
            self.task_stats[msg["task"]] = {k: msg[k] for k in ("releases", "max_response_us",
                                                                 "deadline_misses", "lost_releases")}

    def status(self) -> dict[str, Any]:
        latest, seen, stats = self.latest, self.last_seen_ns, self.task_stats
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
            "last_command": self.last_command,
            "ranges_raw": None if latest["ranges"] is None else latest["ranges"]["raw"],
            "compass_accel": None if latest["compass_accel"] is None else
            {k: latest["compass_accel"][k] for k in ("bearing_deg", "accel_g", "compass_ok")},
            "psoc_task_stats": {TASK_NAMES.get(i, str(i)): v for i, v in sorted(stats.items())},
            "avoidance": None if self.avoidance is None else self.avoidance.status(),
        }

    def close(self) -> None:
        self.telemetry.close()
