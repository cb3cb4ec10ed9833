"""``axebot up --view``: the live run in a browser, served from this process.

One static page (``axebot/views/index.html``, package data, no build step, nothing from
outside) asks ``/api/state`` five times a second and draws the arena, the robot, its
path, its eight GP2D02 rays, the goal, the wheel speeds, the real-time factor, any
lost node and a scrolling timeline of the PSoC's tasks (as the paper's Fig. 6). A
click and a drag on the arena post ``/api/goal``, which goes to the NetPC over the
launcher's own status session (the run's ``tools`` credential), as ``axebot goal``
does.

A fleet: every robot is drawn (its rim, heading, path, rays and goal); one of them is
the selected one (``/api/state?robot=K``, ``/api/goal`` with ``"robot": K``), whose
goal a click and a drag set and whose wheels and task timeline the page shows.

Where each part comes from: pose, goal, mode, wheels, ranges, pacing and node health
from the status queries (:class:`axebot.status_feed.StatusFeed`); a robot's rays from
the bytes its NetPC last received (what its avoidance acts on; the PSoC's until the
NetPC has some); the path from the tail of the robot's ``ground_truth.csv`` (every
10 ms of virtual time, whatever the polling rate); the timeline from the tail of its
``psoc_trace.msgpack``; a node's death from ``failure.json``. These files are on disk
at least every 100 ms of virtual time; robot K >= 2 writes its own in ``robotK/``.

The server (:mod:`axebot.view_http`, on aiohttp) listens on 127.0.0.1 unless the user
names another address (never a wildcard such as 0.0.0.0: one named address); it answers
only requests whose Host is its own address, and a goal only as JSON from its own page,
so another site open in the same browser cannot drive the robot. Listening beyond
loopback, it also asks every goal for the view's token (``X-Axebot-Token``), which the
page takes from the address the launcher prints (``?token=...``; also in the run's
``credentials/view_token``, mode 0600).

A goal's body is read strictly (:func:`goal_request`): JSON nested too deeply or with
NaN, a coordinate that is not a number (``true`` is no 1.0), a robot that is not an
integer, an unknown key: each a 400 saying so.
"""

from __future__ import annotations

import csv
import hmac
import io
import ipaddress
import json
import math
import secrets
import threading
from importlib import resources
from pathlib import Path
from typing import Any

import msgpack

from axebot.client import goal_type
from axebot.fleet_status import robot_status
from axebot.palette import ROBOT_COLOURS
from axebot.status_feed import StatusFeed
from axebot.view_http import BadRequest, ViewServer
from network import fleet
from network.access import CREDENTIALS_DIR, private_folder, write_private
from network.errors import UserError
from network import run_files

TIMELINE_NS = 200_000_000          # the timeline shows the newest 200 ms: four kinematic periods
PATH_STEP_M = 0.002                # a path point every 2 mm of travel keeps a long run light
PATH_MAX_POINTS = 20_000
TOKEN_FILE = "view_token"
GOAL_KEYS = ("x_m", "y_m", "theta_rad")


def parse_address(text: str | None) -> tuple[str, int]:
    """``--view [PORT | HOST:PORT]``: 127.0.0.1 and a free port unless the user says."""
    if text in (None, ""):
        return "127.0.0.1", 0
    host, _, port = text.rpartition(":")
    try:
        number = int(port)
    except ValueError:
        raise UserError(f"--view {text!r}: give a port (8080) or HOST:PORT (127.0.0.1:8080)") from None
    if not 0 <= number <= 65535:
        raise UserError(f"--view {text!r}: a port is 0 to 65535")
    host = host.strip("[]") or "127.0.0.1"
    try:
        wildcard = ipaddress.ip_address(host).is_unspecified
    except ValueError:
        wildcard = False                  # a name: the server listens where it resolves
    if wildcard:
        raise UserError(f"--view {text!r}: name the one address to listen on, not a wildcard "
                        "(which would serve goals on every interface)")
    return host, number


def is_loopback(host: str) -> bool:
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return host == "localhost"


def robot_number(value: Any, robots: int) -> int:
    """The robot a request names (default 1), or a BadRequest saying which the run has."""
    if value is None:
        return 1
    number = value
    if isinstance(value, str):
        try:
            number = int(value)
        except ValueError:
            number = None
    if isinstance(number, bool) or not isinstance(number, int) or not 1 <= number <= robots:
        raise BadRequest(f"robot {value!r}: this run has " +
                         ("one robot, 1" if robots == 1 else f"robots 1 to {robots}"))
    return number


def _no_constant(name: str) -> Any:
    raise BadRequest(f"{name} is not a JSON number")


def goal_request(body: bytes, robots: int) -> tuple[int, tuple[Any, Any, Any]]:
    """A goal's body, strictly: a JSON object of the three coordinates as numbers (not
    booleans, not strings) and an optional integer robot; the robot and the raw
    coordinates, or a BadRequest saying what is wrong."""
    try:
        request = json.loads(body.decode("utf-8"), parse_constant=_no_constant)
    except UnicodeDecodeError:
        raise BadRequest("a goal is JSON text (UTF-8)") from None
    except RecursionError:
        raise BadRequest("a goal is a flat JSON object; this one is nested too deeply") from None
    except json.JSONDecodeError as err:
        raise BadRequest(f"a goal is JSON ({err.msg} at byte {err.pos})") from None
    if not isinstance(request, dict):
        raise BadRequest('a goal is a JSON object {"x_m", "y_m", "theta_rad"[, "robot"]}')
    unknown = sorted(set(request) - {*GOAL_KEYS, "robot"})
    missing = [k for k in GOAL_KEYS if k not in request]
    if unknown or missing:
        raise BadRequest(f"a goal has x_m, y_m, theta_rad and an optional robot; "
                         f"{'unknown ' + ', '.join(unknown) if unknown else 'missing ' + ', '.join(missing)}")
    for key in GOAL_KEYS:
        value = request[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise BadRequest(f"{key} = {json.dumps(value)[:40]}: a coordinate is a JSON number")
    robot = request.get("robot", 1)
    if isinstance(robot, bool) or not isinstance(robot, int):
        raise BadRequest(f"robot = {json.dumps(robot)[:40]}: a robot is a JSON integer")
    return robot_number(robot, robots), tuple(request[k] for k in GOAL_KEYS)


def _value(entry: Any) -> Any:
    """A scenario parameter: ``{value, unit, source}`` or a bare value."""
    return entry["value"] if isinstance(entry, dict) and "value" in entry else entry


def wheel_step_radps(scenario: dict[str, Any]) -> float | None:
    """The smallest wheel speed the PSoC measures but zero: one encoder count in one T_M
    (2π / (1216 counts × 10 ms) = 0.52 rad/s for the AxeBot), so a wheel at rest reads
    0 or ±this when the plant's shaft sits on a count's edge."""
    control = scenario.get("psoc", {}).get("control", {})
    counts, t_m_ms = _value(control.get("encoder_counts_per_rev")), _value(control.get("t_m_ms"))
    if not all(isinstance(v, (int, float)) and v > 0 for v in (counts, t_m_ms)):
        return None
    return 2 * math.pi / (counts * t_m_ms / 1000.0)


def scene(scenario: dict[str, Any]) -> dict[str, Any]:
    """What does not change during a run: the walls, the robots' number, size and colours, the sensors."""
    plant = scenario.get("plant", {})
    gp = plant.get("gp2d02", {})
    return {"robot_colours": list(ROBOT_COLOURS), "wheel_step_radps": wheel_step_radps(scenario),
            "t_m_ms": _value(scenario.get("psoc", {}).get("control", {}).get("t_m_ms")),
            "run": scenario.get("name"), "description": scenario.get("description"),
            "robots": fleet.robot_count(scenario),
            "walls": _value(plant.get("arena", {}).get("walls", [])),
            "rim_radius_m": _value(plant.get("body", {}).get("rim_radius", 0.09)),
            "mount_angles_deg": _value(gp.get("mount_angles_deg", [])),
            "max_range_m": _value(gp.get("max_range_cm", 80.0)) / 100.0,
            "wheel_limit_radps": scenario.get("psoc", {}).get("control", {}).get("wheel_limit_radps", 45.0),
            "timeline_ns": TIMELINE_NS}


def ray_length_m(raw: int, gp2d02: dict[str, Any]) -> float | None:
    """The distance a GP2D02 byte says, by the inverse of the sensor's curve
    (``D = offset + gain / (L_cm + shift)``) between its fold and its maximum range;
    None for an invalid byte (255) or one below the curve at the maximum range."""
    offset, gain = _value(gp2d02.get("curve_offset", 48.7)), _value(gp2d02.get("curve_gain", 2582.0))
    shift = _value(gp2d02.get("curve_shift_cm", 4.6))
    fold, far = _value(gp2d02.get("fold_distance_cm", 8.0)), _value(gp2d02.get("max_range_cm", 80.0))
    if raw >= 255 or raw <= offset:
        return None
    cm = gain / (raw - offset) - shift
    return None if cm > far else max(cm, fold) / 100.0


def rays(pose: dict[str, Any], raws: list[int], scenario: dict[str, Any]) -> list[dict[str, Any]]:
    """Each sensor's ray in the world frame, from the rim, as long as its byte says."""
    plant = scenario.get("plant", {})
    gp = plant.get("gp2d02", {})
    rim = _value(plant.get("body", {}).get("rim_radius", 0.09))
    out = []
    for mount_deg, raw in zip(_value(gp.get("mount_angles_deg", [])), raws):
        a = pose["theta_rad"] + math.radians(mount_deg)
        length = ray_length_m(int(raw), gp)
        reach = _value(gp.get("max_range_cm", 80.0)) / 100.0 if length is None else length
        x0, y0 = pose["x_m"] + rim * math.cos(a), pose["y_m"] + rim * math.sin(a)
        out.append({"x0": x0, "y0": y0, "x1": x0 + reach * math.cos(a), "y1": y0 + reach * math.sin(a),
                    "raw": int(raw), "length_m": length})
    return out


class _FileTail:
    """The bytes appended to a file since the last read (the file may not exist yet)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.offset = 0

    def read(self) -> bytes:
        try:
            with open(self.path, "rb") as src:
                src.seek(self.offset)
                data = src.read()
        except FileNotFoundError:
            return b""
        self.offset += len(data)
        return data


class PathTail:
    """The ground truth's path, from the new whole lines of ``ground_truth.csv``."""

    def __init__(self, path: Path) -> None:
        self._tail = _FileTail(path)
        self._partial = b""
        self._columns: list[str] | None = None
        self.points: list[tuple[float, float]] = []

    def update(self) -> None:
        data = self._partial + self._tail.read()
        whole, _, self._partial = data.rpartition(b"\n")
        if not whole:
            self._partial = data
            return
        for row in csv.reader(io.StringIO(whole.decode("ascii", "replace"))):
            if self._columns is None:
                self._columns = row
                continue
            record = dict(zip(self._columns, row))
            try:
                x, y = float(record["x_m"]), float(record["y_m"])
            except (KeyError, ValueError):
                continue
            if not self.points or math.dist(self.points[-1], (x, y)) >= PATH_STEP_M:
                self.points.append((x, y))
        if len(self.points) > PATH_MAX_POINTS:
            del self.points[: len(self.points) - PATH_MAX_POINTS]


class TimelineTail:
    """Who had the PSoC's CPU over the newest ``TIMELINE_NS``, from the trace's new records.

    Segments ``(owner, start_ns, end_ns)``: a task while Running with no ISR on top of it,
    an ISR while it runs (nested ISRs: the innermost), the idle task as ``idle``. The rule
    is the one of ``nodes.rtos.analysis.cpu_segments``, kept incrementally here because a
    live run's trace grows without end.
    """

    def __init__(self, path: Path) -> None:
        self._tail = _FileTail(path)
        self._unpacker = msgpack.Unpacker(raw=False, strict_map_key=False)
        self.header: dict[str, Any] | None = None
        self.tasks: list[str] = []            # highest priority first, as Fig. 6 stacks them
        self.isrs: list[str] = []
        self.segments: list[tuple[str, int, int]] = []
        self.t_ns = 0
        self._running: str | None = None
        self._isr_stack: list[str] = []
        self._since = 0

    def _owner(self) -> str | None:
        return self._isr_stack[-1] if self._isr_stack else self._running

    def _close(self, t_ns: int) -> None:
        owner = self._owner()
        if owner is not None and t_ns > self._since:
            last = self.segments[-1] if self.segments else None
            if last and last[0] == owner and last[2] == self._since:
                self.segments[-1] = (owner, last[1], t_ns)
            else:
                self.segments.append((owner, self._since, t_ns))
        self._since = max(self._since, t_ns)

    def update(self) -> None:
        self._unpacker.feed(self._tail.read())
        for record in self._unpacker:
            if self.header is None:
                self.header = record if isinstance(record, dict) else {}
                tasks = self.header.get("tasks", {}) or {}
                self.tasks = sorted(tasks, key=lambda n: -int(tasks[n].get("priority", 0) or 0))
                continue
            if not isinstance(record, (list, tuple)) or len(record) < 3:
                continue
            t_ns, kind, name = record[0], record[1], record[2]
            arg = record[3] if len(record) > 3 else None
            if kind not in ("task_state", "isr_enter", "isr_exit"):
                self.t_ns = max(self.t_ns, t_ns)
                continue
            self._close(t_ns)
            self.t_ns = max(self.t_ns, t_ns)
            if kind == "task_state":
                if arg == "running":
                    self._running = name
                    if name not in self.tasks:
                        self.tasks.append(name)
                elif self._running == name:
                    self._running = None
            elif kind == "isr_enter":
                self._isr_stack.append(name)
                if name not in self.isrs:
                    self.isrs.append(name)
            elif name in self._isr_stack:
                del self._isr_stack[len(self._isr_stack) - 1 - self._isr_stack[::-1].index(name)]
        horizon = self.t_ns - TIMELINE_NS
        keep = next((i for i, seg in enumerate(self.segments) if seg[2] > horizon), len(self.segments))
        del self.segments[:keep]

    def view(self) -> dict[str, Any]:
        current = self._owner()
        open_segment = [(current, self._since, self.t_ns)] if current is not None and self.t_ns > self._since else []
        return {"t_ns": self.t_ns, "tasks": self.tasks, "isrs": self.isrs,
                "segments": [list(s) for s in self.segments + open_segment]}


class WebView:
    """The HTTP server and what it shows; ``start()``, ``url``, ``close()``."""

    def __init__(self, feed: StatusFeed, run_dir: Path, scenario: dict[str, Any],
                 host: str = "127.0.0.1", port: int = 0, require_token: bool | None = None) -> None:
        self.feed = feed
        self.run_dir = run_dir
        self.scenario = scenario
        self.scene = scene(scenario)
        self.robots = self.scene["robots"]
        self.page = resources.files("axebot.views").joinpath("index.html").read_bytes()
        # every robot's tails follow their files whichever robot the page shows, so a
        # newly selected robot's timeline is there at once, not after its whole trace
        numbers = range(1, self.robots + 1)
        self.paths = {k: PathTail(fleet.robot_dir(run_dir, k) / run_files.GROUND_TRUTH) for k in numbers}
        self.timelines = {k: TimelineTail(fleet.robot_dir(run_dir, k) / "psoc_trace.msgpack") for k in numbers}
        self._lock = threading.Lock()
        self.goals_sent = 0
        # beyond loopback a goal needs the view's token (a test may ask for it on loopback)
        if require_token is None:
            require_token = not is_loopback(host)
        self.token = secrets.token_urlsafe(24) if require_token else None
        self.server = ViewServer(self, host, port)
        if self.token is not None:
            write_private(private_folder(run_dir / CREDENTIALS_DIR) / TOKEN_FILE, self.token + "\n")

    @property
    def url(self) -> str:
        host, port = self.server.address
        return f"http://{'[' + host + ']' if ':' in host else host}:{port}/"

    @property
    def page_url(self) -> str:
        """The page's address with the view's token, if goals need one (for the terminal only)."""
        return self.url if self.token is None else f"{self.url}?token={self.token}"

    def token_ok(self, offered: str | None) -> bool:
        return self.token is None or (offered is not None and hmac.compare_digest(
            offered.encode("utf-8", "replace"), self.token.encode()))

    def robot_of(self, value: Any) -> int:
        return robot_number(value, self.robots)

    def start(self) -> "WebView":
        self.server.start()
        return self

    def close(self) -> None:
        self.server.close()

    def __enter__(self) -> "WebView":
        return self.start()

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def state(self, robot: int = 1) -> dict[str, Any]:
        """Everything the page draws, one snapshot: every robot under ``robots``, and the
        selected robot ``robot`` in detail at the top (its pose as ``robot``)."""
        status = self.feed.latest or {}
        with self._lock:
            for tail in (*self.paths.values(), *self.timelines.values()):
                tail.update()
            paths = {k: list(tail.points) for k, tail in self.paths.items()}
            timeline = self.timelines[robot].view()
        nodes = status.get("nodes", {})
        hub = nodes.get("hub", {})
        robots = [self._robot(robot_status(status, k), paths[k]) for k in range(1, self.robots + 1)]
        chosen = robot_status(status, robot)
        psoc = chosen["firmware"]
        tasks = psoc.get("tasks") or {}
        return {
            "run_id": status.get("run_id"), "t_virtual_s": status.get("t_virtual_s"),
            "speed": hub.get("speed"), "real_time_factor": hub.get("real_time_factor"), "lag_ms": hub.get("lag_ms"),
            "selected": robot, "robots": robots,
            "robot": chosen["ground_truth"], "odometry": chosen["odometry"], "goal": chosen["goal"],
            "mode": psoc.get("mode"), "stop_reason": psoc.get("stop_reason"),
            "wheels": {"speeds_radps": psoc.get("wheel_speeds_radps"),
                       "setpoints_radps": psoc.get("wheel_setpoints_radps")},
            "rays": robots[robot - 1]["rays"],
            "nodes": {role: bool(n.get("alive")) for role, n in nodes.items()},
            "lost_nodes": hub.get("lost_nodes") or {},
            "failure": self._failure(),
            "deadline_misses": {name: t.get("deadline_misses", 0) for name, t in tasks.items()},
            "bus_load": (chosen["can"].get("bus_load") or {}).get("last_second"),
            "timeline": timeline, "goals_sent": self.goals_sent,
            "status_updates": self.feed.updates,
        }

    def _robot(self, r: dict[str, Any], path: list[tuple[float, float]]) -> dict[str, Any]:
        """What the arena shows of one robot."""
        pose = r["ground_truth"]
        raws = r["agent"].get("ranges_raw") or r["firmware"].get("ranges_raw") or []
        return {"robot": r["robot"], "pose": pose, "goal": r["goal"], "mode": r["firmware"].get("mode"),
                "rays": rays(pose, raws, self.scenario) if pose else [], "path": path}

    def _failure(self) -> dict[str, Any] | None:
        return run_files.read_json(self.run_dir, run_files.FAILURE)

    def goal(self, body: bytes) -> dict[str, Any]:
        robot, coordinates = goal_request(body, self.robots)
        goal = goal_type(self.feed.info).validate_goal(*coordinates)   # outside what the goal node takes: 422
        answer = self.feed.send_goal(goal, robot)
        self.goals_sent += 1
        return {"ok": True, "robot": robot, "goal": dict(zip(("x_m", "y_m", "theta_rad"), goal)),
                "t_virtual_s": answer["t_virtual_ns"] / 1e9}
