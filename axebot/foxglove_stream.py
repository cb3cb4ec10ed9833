"""A run as a stream of Foxglove messages, read from the run's own files.

One reader serves both views: ``run.mcap``, written once a run has ended
(``axebot/mcap_record.py``), and the live WebSocket server of ``axebot up --foxglove``
(``axebot/foxglove_live.py``), which calls :meth:`RunStream.poll` while the files grow.
So the live stream and the recording hold the same messages, byte for byte, and neither
adds anything to the time protocol: the files are already the run's record, every line
stamped with its virtual time.

Message times are virtual time in integer ns. The well-known Foxglove schemas are
protobuf, encoded by ``foxglove-sdk`` (https://docs.foxglove.dev/docs/visualization/message-schemas);
what has no well-known schema (wheel speeds, duties, CAN signals, task states) is JSON with
a JSON Schema, which Foxglove's plots and state-transition panel read by field path.
``docs/viewing.md`` lists every topic.

A fleet (``network/fleet.py``): robot 1's messages are those of a one-robot run, so a
one-robot recording is what it always was; robot K's, read from its own directory, are
on the same topics under ``/robotK`` with frames ``robotK/base_link`` and
``robotK/odometry``. The scene topics are the world's: ``/scene/arena`` has every robot's
body, ``/scene/rays`` every robot's rays (entity ``robotK/gp2d02``), so one 3D panel in
the world frame shows the whole fleet.
"""

from __future__ import annotations

import json
import math
import re
import warnings
from operator import attrgetter, itemgetter
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, NamedTuple

import can
import msgpack

from axebot import networks
from network import fleet
from network.can.dbc import DbcCodec, FrameError
from network.errors import UserError
from network.inputs_log import INPUTS_FILE, read_inputs
from nodes.psoc import TRACE_FILE
from nodes.rtos.analysis import is_idle_task
from nodes.rtos.trace import TRACE_FORMAT
from plant import params as plant_params
from plant.sensors.gp2d02 import distance_cm
from network import run_files

with warnings.catch_warnings():
    # the SDK warns about its own deprecated alias module while importing; not ours to fix
    warnings.simplefilter("ignore", DeprecationWarning)
    import foxglove.messages as fm

WORLD, BASE, ODOM = "world", "base_link", "odometry"
CPU_WINDOW_NS = 100_000_000
CIRCLE_POINTS = 181
_NOT_YET = object()                    # what a trace unpacker gives before its next whole record
ISR_ENTER, ISR_EXIT, TASK_STATE, PIN_OR_MARK = range(4)
TRACE_MESSAGE_KINDS = {"isr_enter": ISR_ENTER, "isr_exit": ISR_EXIT, "task_state": TASK_STATE,   # the records
                       "pin": PIN_OR_MARK, "mark": PIN_OR_MARK}                                # the recording reads
READ_BLOCK = 1 << 16                   # a file is read this much at a time: memory stays flat however long the run
CAN_ERR_FLAG = 0x20000000              # candump's error-frame bit in the identifier
UART_STAMP = re.compile(r"^\$AXB,(-?\d+),")
PWM_PIN = re.compile(r"psoc\.pwm([123])")          # the three H-bridges' duty pins (nodes/psoc/peripherals/pwm.py)
SCENE_TOPICS = ("/scene/arena", "/scene/rays")     # the world's: never under a robot's prefix
# robot 1's body keeps its one-robot blue; the others take matplotlib's tab10 order, as a fleet's path.png does
BODY_COLOURS = ((0.2, 0.45, 0.9), (1.0, 0.5, 0.05), (0.17, 0.63, 0.17), (0.58, 0.4, 0.74), (0.55, 0.34, 0.29),
                (0.89, 0.47, 0.76), (0.74, 0.74, 0.13), (0.09, 0.75, 0.81))


class Channel(NamedTuple):
    topic: str
    schema_name: str
    schema_encoding: str               # "protobuf" or "jsonschema"
    schema_data: bytes
    message_encoding: str              # "protobuf" or "json"


class Message(NamedTuple):
    t_ns: int
    topic: str
    data: bytes


def _protobuf(kind: type) -> tuple[str, str, bytes, str]:
    schema = kind.get_schema()
    return schema.name, schema.encoding, bytes(schema.data), "protobuf"


def _json_schema(name: str, properties: dict[str, Any], title: str) -> tuple[str, str, bytes, str]:
    schema = {"title": title, "type": "object", "properties": properties}
    return name, "jsonschema", json.dumps(schema, sort_keys=True).encode(), "json"


def _numbers(names: Iterable[str], what: str = "") -> dict[str, Any]:
    return {name: {"type": "number", **({"description": what} if what else {})} for name in names}


_COMPACT_JSON = json.JSONEncoder(sort_keys=True, separators=(",", ":"))    # json.dumps's, made once


def _json(value: dict[str, Any]) -> bytes:
    return _COMPACT_JSON.encode(value).encode()


class _FloatObject:
    """``_json`` of a dict with these keys and float values (``float()`` of each first),
    formatted: a float's JSON is its repr (as the encoder writes it) but for a NaN or an
    infinity, which go to the encoder. For the rows of a table and a frame's signals, each
    with the same keys message after message."""

    def __init__(self, keys: Iterable[str]) -> None:
        self.keys = sorted(keys)
        # itemgetter of one key gives the value, not a tuple of it
        self._values = itemgetter(*self.keys) if len(self.keys) > 1 else lambda d: tuple(d[k] for k in self.keys)
        self._format = "{" + ",".join(json.dumps(k).replace("%", "%%") + ":%s" for k in self.keys) + "}"

    def __call__(self, values: dict[str, Any]) -> bytes:
        reprs = tuple(map(repr, map(float, self._values(values))))
        if "n" in "".join(reprs):      # "nan", "inf": a finite float's repr has no n
            return _json({k: float(values[k]) for k in self.keys})
        return (self._format % reprs).encode()


def _pwm_json(duties: list[float], changed: int) -> bytes:
    """``_json`` of a PWM message, formatted: a float's JSON is its repr (as the encoder
    writes it) but for a NaN or an infinity, which go to the encoder."""
    d1, d2, d3 = map(repr, duties)
    if "n" in d1 + d2 + d3:        # "nan", "inf": a finite float's repr has no n
        return _json({"duty1": duties[0], "duty2": duties[1], "duty3": duties[2], "changed": changed})
    return ('{"changed":%d,"duty1":%s,"duty2":%s,"duty3":%s}' % (changed, d1, d2, d3)).encode()



def _yaw(theta: float) -> Any:
    return fm.Quaternion(x=0.0, y=0.0, z=math.sin(theta / 2.0), w=math.cos(theta / 2.0))


def _pose(x: float, y: float, theta: float, z: float = 0.0) -> Any:
    return fm.Pose(position=fm.Vector3(x=x, y=y, z=z), orientation=_yaw(theta))


def _colour(r: float, g: float, b: float, a: float = 1.0) -> Any:
    return fm.Color(r=r, g=g, b=b, a=a)


def ns_of_decimal(text: str) -> int:
    """``"12.000084"`` (seconds) → 12000084000 ns exactly, as no float could for a large base."""
    whole, _, frac = text.partition(".")
    return int(whole) * 1_000_000_000 + int((frac + "000000000")[:9])


def run_epoch_ns(scenario: dict[str, Any]) -> int:
    """What the stamps of ``can.log`` and of the recording add to virtual time: the run's
    ``[run] epoch_s`` (2015-01-01 in the built-in scenarios; 0 puts them at 1970)."""
    from network.conductor import run_settings
    return run_settings(scenario)["epoch_s"] * 1_000_000_000


def parse_candump(line: str) -> tuple[str, can.Message] | None:
    """``(timestamp text, frame)`` of one ``candump -l`` line as python-can writes it; None
    for a line that is not one."""
    parts = line.split()
    if len(parts) < 3 or not (parts[0].startswith("(") and parts[0].endswith(")")) or "#" not in parts[2]:
        return None
    ident, _, data = parts[2].partition("#")
    try:
        arbitration_id = int(ident, 16)
        error = len(ident) == 8 and bool(arbitration_id & CAN_ERR_FLAG)
        remote = data.startswith("R")
        payload = b"" if remote or error else bytes.fromhex(data.lstrip("#"))
    except ValueError:
        return None
    return parts[0][1:-1], can.Message(arbitration_id=arbitration_id, is_extended_id=len(ident) == 8 and not error,
                                       is_remote_frame=remote, is_error_frame=error, data=payload,
                                       dlc=len(payload), is_rx=len(parts) < 4 or parts[3] != "T")


class TextLines:
    """The whole lines a growing text file has gained since the last read."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._offset = 0
        self._rest = b""

    def read(self, final: bool = False) -> list[str]:
        return list(self.lines(final))

    def lines(self, final: bool = False) -> Iterator[str]:
        """The new lines, one block of the file at a time; ``final`` also takes a last line
        without its newline."""
        try:
            src = open(self.path, "rb")
        except FileNotFoundError:
            return
        with src:
            src.seek(self._offset)
            while chunk := src.read(READ_BLOCK):
                self._offset += len(chunk)
                lines = (self._rest + chunk).split(b"\n")
                self._rest = lines.pop()
                for line in lines:
                    yield line.decode("utf-8", "replace").rstrip("\r")
        if final and self._rest:
            rest, self._rest = self._rest, b""
            yield rest.decode("utf-8", "replace").rstrip("\r")

    def skip_to_end(self, start: int = 0) -> None:
        """Go on from the file's present end (a line being written there is kept for the next
        read), reading back from the end only as far as its last newline, not after ``start``."""
        try:
            src = open(self.path, "rb")
        except FileNotFoundError:
            return
        with src:
            size = src.seek(0, 2)
            block = READ_BLOCK
            while True:
                begin = max(start, size - block)
                src.seek(begin)
                tail = src.read(size - begin)
                cut = tail.rfind(b"\n")
                if cut >= 0 or begin == start:
                    self._offset, self._rest = size, tail[cut + 1:]
                    return
                block *= 4


class CsvTable:
    def __init__(self, path: Path) -> None:
        self._lines = TextLines(path)
        self.columns: list[str] | None = None

    def rows(self, final: bool = False) -> list[dict[str, float]]:
        return list(self.iter_rows(final))

    def skip_to_end(self) -> None:
        """Go on from the table's present end: its header read, the rows there skipped unread."""
        try:
            with open(self._lines.path, "rb") as src:
                header = src.readline()
        except FileNotFoundError:
            return
        if header.endswith(b"\n"):        # else the header is still being written: the next read takes it
            self.columns = header.decode("utf-8", "replace").rstrip("\n").rstrip("\r").split(",")
            self._lines.skip_to_end(start=len(header))

    def iter_rows(self, final: bool = False) -> Iterator[dict[str, float]]:
        for line in self._lines.lines(final):
            if not line:
                continue
            if self.columns is None:
                self.columns = line.split(",")
                continue
            values = line.split(",")
            if len(values) == len(self.columns):
                yield dict(zip(self.columns, map(float, values)))

    def last_t_ns(self) -> int:
        """The time of the table's last whole row (-1 without one), read from the file's end;
        what :meth:`rows` would end on with ``final``."""
        try:
            src = open(self._lines.path, "rb")
        except FileNotFoundError:
            return -1
        with src:
            columns = None
            while columns is None:
                line = src.readline()
                if not line:
                    return -1
                text = line.decode("utf-8", "replace").rstrip("\n").rstrip("\r")
                columns = text.split(",") if text else None
            body, size, block = src.tell(), src.seek(0, 2), READ_BLOCK
            while True:
                start = max(body, size - block)
                src.seek(start)
                lines = src.read(size - start).split(b"\n")
                if start > body:
                    lines.pop(0)              # the block began inside a line
                for line in reversed(lines):
                    text = line.decode("utf-8", "replace").rstrip("\r")
                    values = text.split(",")
                    if text and len(values) == len(columns):
                        return int(float(values[columns.index("t_ns")]))
                if start == body:
                    return -1
                block *= 4


class _CpuLoad:
    """Busy fraction of each 100 ms of the PSoC, as ``nodes.rtos.analysis.cpu_segments``
    counts it (an ISR, or any task but idle, has the CPU), one window at a time: who has the
    CPU (``RunStream._trace_events`` follows the trace's records) and the open window's count."""

    def __init__(self, window_ns: int = CPU_WINDOW_NS) -> None:
        self.window_ns = window_ns
        self.window_end = window_ns
        self.running: str | None = None
        self.isrs: list[str] = []
        self.busy = False              # whether an ISR or a task but idle has the CPU now
        self.since = 0
        self.busy_ns = 0

    def advance(self, t_ns: int) -> list[tuple[int, float]]:
        done = []
        while t_ns >= self.window_end:
            if self.busy:
                self.busy_ns += self.window_end - self.since
            done.append((self.window_end, self.busy_ns / self.window_ns))
            self.since, self.busy_ns = self.window_end, 0
            self.window_end += self.window_ns
        if self.busy and t_ns > self.since:
            self.busy_ns += t_ns - self.since
        self.since = max(self.since, t_ns)
        return done


STATIC_CHANNELS = {
    "/tf": _protobuf(fm.FrameTransform),
    "/ground_truth/pose": _protobuf(fm.PoseInFrame),
    "/odometry/tf": _protobuf(fm.FrameTransform),
    "/odometry/pose": _protobuf(fm.PoseInFrame),
    "/goal": _protobuf(fm.PoseInFrame),
    "/reference/pose": _protobuf(fm.PoseInFrame),
    "/reference/path": _protobuf(fm.PosesInFrame),
    "/scene/arena": _protobuf(fm.SceneUpdate),
    "/scene/rays": _protobuf(fm.SceneUpdate),
    "/uart": _protobuf(fm.Log),
    "/psoc/events": _protobuf(fm.Log),
    "/psoc/wheel_setpoints": _json_schema("axebot.WheelSetpoints", _numbers(
        ("wheel1_radps", "wheel2_radps", "wheel3_radps")), "wheel set-points of the kinematic task (Eq. 7), rad/s"),
    "/psoc/pwm": _json_schema("axebot.PwmDuties", {**_numbers(("duty1", "duty2", "duty3")),
                                                   "changed": {"type": "integer"}},
                              "signed PWM duty of each H-bridge (compare/period x direction), -1..1"),
    "/psoc/cpu_load": _json_schema("axebot.CpuLoad", _numbers(("load", "window_s")),
                                   "busy fraction of the PSoC CPU in the window ending at the message's time"),
    "/can/frames": _json_schema("axebot.CanFrame", {
        "id": {"type": "integer"}, "id_hex": {"type": "string"}, "extended": {"type": "boolean"},
        "remote": {"type": "boolean"}, "error": {"type": "boolean"}, "dlc": {"type": "integer"},
        "data": {"type": "string", "description": "payload, hex"}, "name": {"type": "string"}},
        "a frame as can.log has it, named by the DBC"),
}
TASK_STATE_SCHEMA = _json_schema("axebot.TaskState", {"task": {"type": "string"}, "state": {"type": "string"}},
                                 "a PSoC task's FreeRTOS state from the kernel trace")


def _can_signal_schema(codec: DbcCodec, name: str) -> tuple[str, str, bytes, str]:
    spec = codec.database().get_message_by_name(name)
    files = ", ".join(p.name for p in codec.paths)
    return _json_schema(f"axebot.can.{name}", {
        s.name: {"type": "number", "description": s.unit or ""} for s in spec.signals},
        f"CAN 0x{spec.frame_id:03X} {name} decoded by {files}")


def run_codec(run_dir: Path) -> DbcCodec:
    """The DBCs of the run's network's first CAN bus, as one codec (what can.log is decoded by)."""
    net = networks.of_run(run_dir)
    return DbcCodec(*(net.dbc_paths(net.can[0]) if net.can else ()))


class _Robot:
    """One robot's files, what has been read of them, and its names in the stream: robot 1
    keeps the one-robot topics and frames (``/tf``, ``base_link``), robot K >= 2 has them
    under ``/robotK`` and ``robotK/`` (``/robot2/tf``, ``robot2/base_link``)."""

    def __init__(self, run_dir: Path, scenario: dict[str, Any], k: int) -> None:
        self.k = k
        self.dir = fleet.robot_dir(run_dir, k)
        self.prefix = "" if k == 1 else f"/robot{k}"
        frames = "" if k == 1 else f"robot{k}/"
        self.base, self.odom = frames + BASE, frames + ODOM
        self.entity = "robot" if k == 1 else f"robot{k}"          # its body in /scene/arena
        self.rays_entity = "gp2d02" if k == 1 else f"robot{k}/gp2d02"   # its rays in /scene/rays
        self.psoc = fleet.role("psoc", k)
        self.mission = fleet.robot_scenario(scenario, k).get("mission", [])
        self.truth = CsvTable(self.dir / run_files.GROUND_TRUTH)
        self.telemetry = CsvTable(self.dir / run_files.TELEMETRY)
        self.can = TextLines(self.dir / run_files.CAN_LOG)
        self.uart = TextLines(self.dir / "uart.log")
        self.trace_offset = 0
        self.trace = msgpack.Unpacker(raw=False, strict_map_key=False)
        self.trace_header: dict[str, Any] | None = None
        self.cpu = _CpuLoad()
        self.duties = [0.0, 0.0, 0.0]
        self.uart_t_ns = 0
        self.uart_line = 0
        self.now_ns = -1                   # its ground truth's latest instant: commands up to it are shown
        self.told: set[tuple] = set()
        self.task_states: dict[tuple[str, str], Message] = {}     # each state's first message, its topic and bytes

    def file(self, name: str) -> str:
        """``name`` as the run directory has it (``robot2/uart.log``)."""
        return name if self.k == 1 else f"robot{self.k}/{name}"


class RunStream:
    """The messages of one run directory; :meth:`poll` returns what its files have
    gained since the last call, in virtual-time order within one poll.

    ``channels`` grows as topics first appear (a topic with no message has no channel).
    A fleet's robots each have their own channels (``_Robot``); the scene topics are the
    world's and show every robot.
    """

    def __init__(self, run_dir: Path) -> None:
        self.run_dir = Path(run_dir)
        self.scenario = json.loads((self.run_dir / run_files.SCENARIO).read_text())
        # the AxeBot's scene (its arena, body and GP2D02 rays) where the run has its plant; any
        # network's poses, commands and CAN frames (by its own DBCs) from the files it wrote
        self.scene = isinstance(self.scenario.get("plant"), dict)
        self.walls, self.rim_radius_m, self.gp2d02, self.mount_angles = (), 0.0, None, ()
        if self.scene:
            plant = plant_params.read(self.scenario["plant"])
            self.walls = plant.arena.walls
            self.rim_radius_m = plant.body.rim_radius
            self.gp2d02 = plant.gp2d02
            self.mount_angles = tuple(math.radians(a) for a in plant.gp2d02.mount_angles_deg)
        self.pwm_period = None
        if isinstance(self.scenario.get("psoc"), dict):
            from nodes.psoc.config import load_psoc_config
            self.pwm_period = load_psoc_config(self.scenario).peripherals.pwm_period_counts
        # every message and stamp is the run's epoch plus virtual time, as can.log's are
        self.epoch_ns = run_epoch_ns(self.scenario)
        self.codec = run_codec(self.run_dir)
        self._schemas: dict[str, tuple] = {}
        self._pwm_pins: dict[str, int | None] = {}
        self._ray_primitives: dict[tuple[int, int], tuple[Any, Any, Any]] = {}
        self._signals_json: dict[str, _FloatObject] = {}
        self.channels: dict[str, Channel] = {}
        self.robots = [_Robot(self.run_dir, self.scenario, k)
                       for k in range(1, fleet.robot_count(self.scenario) + 1)]
        self._started = False

    def _stamp(self, t_ns: int) -> Any:
        """A Foxglove timestamp of virtual instant ``t_ns``: on the run's epoch, as the log times."""
        t_ns += self.epoch_ns
        return fm.Timestamp(sec=t_ns // 1_000_000_000, nsec=t_ns % 1_000_000_000)

    # -- the stream -----------------------------------------------------------------
    def poll(self, final: bool = False) -> list[Message]:
        """New messages since the last poll; ``final`` once the run has ended (takes a
        file's last line even without its newline, and closes the last CPU window)."""
        out = [msg for source in self._sources(final) for msg in source]
        out.sort(key=_TIME)      # stable: one instant keeps the sources' order
        return out

    def stream(self) -> Iterator[Message]:
        """Every message of an ended run, in the order one final :meth:`poll` returns them,
        each file read once a block at a time: memory stays flat however long the run.

        Each source is in time order, so merging them (ties in the sources' order) is the
        poll's stable sort (:func:`merge_in_windows`); a source that goes back in time
        raises :class:`OutOfOrder`."""
        for r in self.robots:
            # the commands up to the ground truth's end, as the poll has them once it read it all
            r.now_ns = r.truth.last_t_ns()
        return merge_in_windows(self._sources(final=True, eager_commands=True))

    def _sources(self, final: bool, eager_commands: bool = False) -> list[Iterable[Message]]:
        sources: list[Iterable[Message]] = []
        if not self._started:
            self._started = True
            if self.scene:
                sources.append([self._arena(self._emitter(self.robots[0]))])
        for r in self.robots:
            emit = self._emitter(r)
            commands = self._commands(r, emit)
            sources += [self._ground_truth(r, emit, final), self._odometry(r, emit, final),
                        list(commands) if eager_commands else commands, self._can_frames(r, emit, final),
                        self._trace_events(r, emit, final), self._uart_lines(r, emit, final)]
        return sources

    def _emitter(self, r: _Robot) -> Callable[..., Message]:
        """``emit(t, topic, data)``: robot r's message, its topics under its prefix, the scene's as they are."""
        channels, prefix, epoch_ns = self.channels, r.prefix, self.epoch_ns

        def emit(t_ns: int, topic: str, data: bytes, schema: tuple | None = None) -> Message:
            name = topic if topic in SCENE_TOPICS else prefix + topic
            if name not in channels:
                channels[name] = Channel(name, *(schema or STATIC_CHANNELS[topic]))
            return Message(t_ns + epoch_ns, name, data)
        return emit

    # -- sources --------------------------------------------------------------------
    def _arena(self, emit) -> Message:
        # a mid grey: the walls show on the dark and on the light theme's background alike
        wall_colour = _colour(0.45, 0.48, 0.52)
        walls = []
        for polygon in self.walls:
            points = [fm.Point3(x=float(x), y=float(y), z=0.0) for x, y in polygon]
            kind = fm.LinePrimitiveLineType.LineLoop if len(points) > 2 else fm.LinePrimitiveLineType.LineStrip
            walls.append(fm.LinePrimitive(type=kind, pose=_pose(0.0, 0.0, 0.0), thickness=0.05,
                                          scale_invariant=False, points=points, color=wall_colour))
        rim = 2.0 * self.rim_radius_m
        arena = fm.SceneEntity(timestamp=self._stamp(0), frame_id=WORLD, id="arena", frame_locked=False, lines=walls)
        bodies = [fm.SceneEntity(
            timestamp=self._stamp(0), frame_id=r.base, id=r.entity, frame_locked=True,
            cylinders=[fm.CylinderPrimitive(pose=_pose(0.0, 0.0, 0.0, 0.04), size=fm.Vector3(x=rim, y=rim, z=0.08),
                                            bottom_scale=1.0, top_scale=1.0,
                                            color=_colour(*BODY_COLOURS[(r.k - 1) % len(BODY_COLOURS)], 0.8))],
            arrows=[fm.ArrowPrimitive(pose=_pose(0.0, 0.0, 0.0, 0.09), shaft_length=0.08, shaft_diameter=0.02,
                                      head_length=0.04, head_diameter=0.05, color=_colour(1.0, 1.0, 1.0))])
            for r in self.robots]
        return emit(0, "/scene/arena", fm.SceneUpdate(entities=[arena, *bodies]).encode())

    def _ground_truth(self, r: _Robot, emit, final: bool) -> Iterator[Message]:
        for msg in self._poses(emit, r.truth, final, ("x_m", "y_m", "theta_rad"), r.base,
                               ("/tf", "/ground_truth/pose", "/ground_truth/state"), "axebot.GroundTruth",
                               "the plant's state (ground_truth.csv): pose, body velocity, wheel speeds"):
            r.now_ns = msg.t_ns
            yield msg

    def _odometry(self, r: _Robot, emit, final: bool) -> Iterator[Message]:
        return self._poses(emit, r.telemetry, final, ("odom_x_m", "odom_y_m", "odom_theta_rad"), r.odom,
                           ("/odometry/tf", "/odometry/pose", "/odometry/state"), "axebot.Odometry",
                           "what the NetPC received (telemetry.csv): odometry, measured wheel speeds")

    def _poses(self, emit, table: CsvTable, final: bool, keys: tuple[str, str, str], child: str,
               topics: tuple[str, str, str], schema: str, title: str) -> Iterator[Message]:
        """A transform, a pose and every column of each new row of a pose table."""
        tf_topic, pose_topic, state_topic = topics
        columns = state = None
        for row in table.iter_rows(final):
            if columns is None:
                columns = _json_schema(schema, _numbers(c for c in table.columns if c != "t_ns"), title)
                state = _FloatObject(k for k in row if k != "t_ns")
            t = int(row["t_ns"])
            x, y, theta = (row[k] for k in keys)
            stamp = self._stamp(t)
            yield emit(t, tf_topic, fm.FrameTransform(
                timestamp=stamp, parent_frame_id=WORLD, child_frame_id=child,
                translation=fm.Vector3(x=x, y=y, z=0.0), rotation=_yaw(theta)).encode())
            yield emit(t, pose_topic, fm.PoseInFrame(timestamp=stamp, frame_id=WORLD, pose=_pose(x, y, theta)).encode())
            yield emit(t, state_topic, state(row), columns)

    def _commands(self, r: _Robot, emit) -> Iterator[Message]:
        """Goals and circles at the instant they were told (the mission's at_s, a CLI
        input's virtual time), once the robot's ground truth has reached it."""
        steps = [(int(round(float(s.get("at_s", 0.0)) * 1e9)), s) for s in r.mission]
        try:
            live = read_inputs(self.run_dir / INPUTS_FILE)
        except UserError:      # a line being written: the next poll reads it whole
            live = []
        steps += [(line["t_ns"], {line["cmd"]: line[line["cmd"]]}) for line in live if line.get("robot", 1) == r.k]
        for t, step in sorted(steps, key=lambda s: s[0]):
            key = (t, json.dumps(step, sort_keys=True))
            if t > r.now_ns or key in r.told:
                continue
            if "goal" in step:
                x, y, theta = (float(v) for v in step["goal"])
                r.told.add(key)
                yield emit(t, "/goal", fm.PoseInFrame(timestamp=self._stamp(t), frame_id=WORLD,
                                                      pose=_pose(x, y, theta)).encode())
            elif "trajectory" in step:
                traj = step["trajectory"]
                radius, heading = float(traj["radius_m"]), float(traj.get("theta_rad", 0.0))
                poses = [_pose(radius * math.cos(a), radius * math.sin(a), heading)
                         for a in (2.0 * math.pi * k / (CIRCLE_POINTS - 1) for k in range(CIRCLE_POINTS))]
                r.told.add(key)
                yield emit(t, "/reference/path", fm.PosesInFrame(timestamp=self._stamp(t), frame_id=WORLD,
                                                                 poses=poses).encode())

    def _can_frames(self, r: _Robot, emit, final: bool) -> Iterator[Message]:
        for line in r.can.lines(final):
            parsed = parse_candump(line)
            if parsed is None:
                continue
            stamp, msg = parsed
            t = ns_of_decimal(stamp) - self.epoch_ns
            try:
                name, signals = self.codec.decode(msg)
            except FrameError:
                name, signals = "", None
            width = 8 if msg.is_extended_id or msg.is_error_frame else 3
            yield emit(t, "/can/frames", _json({
                "id": msg.arbitration_id, "id_hex": f"{msg.arbitration_id:0{width}X}", "extended": msg.is_extended_id,
                "remote": msg.is_remote_frame, "error": msg.is_error_frame, "dlc": msg.dlc,
                "data": bytes(msg.data).hex().upper(), "name": name}))
            if signals is not None:
                if name not in self._schemas:
                    self._schemas[name] = _can_signal_schema(self.codec, name)
                signals_json = self._signals_json.get(name)
                if signals_json is None or signals_json.keys != sorted(signals):
                    signals_json = self._signals_json[name] = _FloatObject(signals)
                yield emit(t, f"/can/{name}", signals_json(signals), self._schemas[name])
                if name == "Ranges" and self.mount_angles:
                    yield self._rays(r, emit, t, [int(signals[f"range{k + 1}"]) for k in range(len(self.mount_angles))])

    def _rays(self, r: _Robot, emit, t: int, readings: list[int]) -> Message:
        """The eight GP2D02 as rays from the rim, as long as the distance each byte stands for."""
        lines, texts, metadata = [], [], []
        for k, byte in enumerate(readings):
            primitives = self._ray_primitives.get((k, byte))
            if primitives is None:    # eight sensors, 256 readings: each ray drawn once
                primitives = self._ray_primitives[(k, byte)] = self._ray(k, byte)
            lines.append(primitives[0])
            texts.append(primitives[1])
            metadata.append(primitives[2])
        # one topic for every robot's rays, told apart by entity id: a 3D panel showing
        # /scene/rays shows the whole fleet's
        entity = fm.SceneEntity(timestamp=self._stamp(t), frame_id=r.base, id=r.rays_entity, frame_locked=True,
                                lines=lines, texts=texts, metadata=metadata)
        return emit(t, "/scene/rays", fm.SceneUpdate(entities=[entity]).encode())

    def _ray(self, k: int, byte: int) -> tuple[Any, Any, Any]:
        """Sensor k's ray for reading ``byte``: its line, its label, its metadata entry."""
        angle = self.mount_angles[k]
        length_cm = distance_cm(byte, self.gp2d02)
        c, s = math.cos(angle), math.sin(angle)
        start = fm.Point3(x=self.rim_radius_m * c, y=self.rim_radius_m * s, z=0.05)
        shown_cm = self.gp2d02.far_distance_cm if length_cm is None else length_cm
        reach = self.rim_radius_m + shown_cm / 100.0
        end = fm.Point3(x=reach * c, y=reach * s, z=0.05)
        colour = (_colour(0.5, 0.5, 0.5, 0.35) if length_cm is None else
                  _colour(1.0, 0.6, 0.0) if length_cm > self.gp2d02.max_range_cm else _colour(0.1, 0.9, 0.3))
        line = fm.LinePrimitive(type=fm.LinePrimitiveLineType.LineList, pose=_pose(0.0, 0.0, 0.0),
                                thickness=0.015, scale_invariant=False, points=[start, end], color=colour)
        label = "255 invalid" if byte >= 255 else f"{byte}: none" if length_cm is None else \
            f"{byte}: {length_cm:.0f} cm"
        text = fm.TextPrimitive(pose=_pose(reach * c, reach * s, 0.0, 0.08), billboard=True, font_size=12.0,
                                scale_invariant=True, color=colour, text=label)
        return line, text, fm.KeyValuePair(key=f"range{k + 1}", value=str(byte))

    def _trace_events(self, r: _Robot, emit, final: bool) -> Iterator[Message]:
        """The trace's messages: the CPU windows it closes, task states, pins and marks.

        Record by record, the CPU's owner is followed here in local names (a trace has a
        record every few microseconds) and handed back to ``r.cpu`` before a window closes
        and when the file's new records are done, so a later poll goes on from the same state."""
        path = r.dir / TRACE_FILE
        last = None
        # new_message(Message, fields) is Message(*fields) without the named tuple's Python-level __new__
        cpu, states, epoch_ns, new_message = r.cpu, r.task_states, self.epoch_ns, tuple.__new__
        codes = TRACE_MESSAGE_KINDS
        try:
            src = open(path, "rb")
        except FileNotFoundError:
            src = None
        if src is not None:
            with src:
                src.seek(r.trace_offset)
                window_end, since, busy, busy_ns = cpu.window_end, cpu.since, cpu.busy, cpu.busy_ns
                running, isrs = cpu.running, cpu.isrs
                try:
                    while chunk := src.read(READ_BLOCK):
                        r.trace_offset += len(chunk)
                        r.trace.feed(chunk)
                        if r.trace_header is None:
                            header = next(r.trace, _NOT_YET)
                            if header is _NOT_YET:
                                continue            # not all of it yet
                            if not isinstance(header, dict) or header.get("format") != TRACE_FORMAT:
                                raise ValueError(f"{path}: not an AxeBot RTOS trace ({TRACE_FORMAT})")
                            r.trace_header = header
                        record = None
                        for record in r.trace:
                            t_ns, code = record[0], codes.get(record[1])
                            if t_ns >= window_end:
                                cpu.since, cpu.busy, cpu.busy_ns, cpu.running = since, busy, busy_ns, running
                                yield from self._cpu_windows(r, emit, cpu.advance(t_ns))
                                window_end, since, busy_ns = cpu.window_end, cpu.since, cpu.busy_ns
                                if code is None:
                                    continue
                            elif code is None:
                                continue
                            elif code != PIN_OR_MARK and t_ns > since:
                                if busy:
                                    busy_ns += t_ns - since
                                since = t_ns
                            if code == ISR_ENTER:
                                isrs.append(record[2])
                                busy = True
                            elif code == ISR_EXIT:
                                name = record[2]
                                if isrs and isrs[-1] == name:       # the innermost, as nearly always
                                    isrs.pop()
                                elif name in isrs:
                                    del isrs[len(isrs) - 1 - isrs[::-1].index(name)]
                                busy = bool(isrs) or (running is not None and not is_idle_task(running))
                            elif code == TASK_STATE:
                                name, arg = record[2], record[3] if len(record) > 3 else None
                                if arg == "running":
                                    running = name
                                elif running == name:
                                    running = None
                                busy = bool(isrs) or (running is not None and not is_idle_task(running))
                                key = (name, str(arg))
                                message = states.get(key)
                                if message is None:    # a handful of tasks in a handful of states: made once
                                    message = states[key] = emit(t_ns, f"/psoc/task/{name}", _json(
                                        {"task": name, "state": key[1]}), TASK_STATE_SCHEMA)
                                    yield message
                                else:
                                    yield new_message(Message, (t_ns + epoch_ns, message.topic, message.data))
                            else:
                                yield from self._trace_event(r, emit, t_ns, record[1], record[2],
                                                             record[3] if len(record) > 3 else None)
                        if record is not None:
                            last = record[0]
                finally:
                    cpu.since, cpu.busy, cpu.busy_ns, cpu.running = since, busy, busy_ns, running
        if final:
            end = self._run_end_ns()
            if end is not None and (last is None or end >= last):
                yield from self._cpu_windows(r, emit, r.cpu.advance(end))

    def _run_end_ns(self) -> int | None:
        try:
            stats = json.loads((self.run_dir / run_files.HUB_STATS).read_text())
            return int(round(float(stats["t_virtual_s"]) * 1e9))
        except (OSError, ValueError, KeyError, TypeError):
            return None

    def _cpu_windows(self, r: _Robot, emit, windows: Iterable[tuple[int, float]]) -> Iterator[Message]:
        for t, load in windows:
            yield emit(t, "/psoc/cpu_load", _json({"load": load, "window_s": r.cpu.window_ns / 1e9}))

    def _trace_event(self, r: _Robot, emit, t_ns: int, kind: str, name: str, arg: Any) -> Iterator[Message]:
        """A pin's or a mark's message (a task's state is :meth:`_trace_events`' own)."""
        if kind == "pin" and self.pwm_period and self._pwm_index(name) is not None:
            index = self._pwm_index(name)
            r.duties[index] = arg / self.pwm_period
            yield emit(t_ns, "/psoc/pwm", _pwm_json(r.duties, index + 1))
        elif kind == "mark" and name == "wheel_setpoints":
            yield emit(t_ns, "/psoc/wheel_setpoints", _json({f"wheel{k + 1}_radps": float(v) for k, v in enumerate(arg)}))
        elif kind == "mark" and name == "reference":
            x, y, theta = (float(v) for v in arg)
            yield emit(t_ns, "/reference/pose", fm.PoseInFrame(timestamp=self._stamp(t_ns), frame_id=WORLD,
                                                               pose=_pose(x, y, theta)).encode())
        elif kind == "mark":
            level = fm.LogLevel.Info if name == "trajectory_start" else fm.LogLevel.Warning
            yield emit(t_ns, "/psoc/events", fm.Log(timestamp=self._stamp(t_ns), level=level, name=f"{r.psoc}.firmware",
                                                    message=f"{name}: {arg}", file=r.file(TRACE_FILE),
                                                    line=0).encode())

    def _pwm_index(self, pin: str) -> int | None:
        """Which H-bridge's duty ``pin`` is (0, 1, 2), None for another pin; a handful of
        pins, each matched once."""
        index = self._pwm_pins.get(pin, -1)
        if index == -1:
            match = PWM_PIN.fullmatch(pin)
            index = self._pwm_pins[pin] = None if match is None else int(match.group(1)) - 1
        return index

    def _uart_lines(self, r: _Robot, emit, final: bool) -> Iterator[Message]:
        for line in r.uart.lines(final):
            r.uart_line += 1
            if not line:
                continue
            stamp = UART_STAMP.match(line)
            if stamp is not None:
                # the line's own stamp: the firmware's milliseconds when it built the line
                r.uart_t_ns = max(r.uart_t_ns, int(stamp.group(1)) * 1_000_000)
            yield emit(r.uart_t_ns, "/uart", fm.Log(timestamp=self._stamp(r.uart_t_ns), level=fm.LogLevel.Info,
                                                     name=f"{r.psoc}.uart", message=line, file=r.file("uart.log"),
                                                     line=r.uart_line).encode())


class OutOfOrder(ValueError):
    """A run file whose records go back in time: only a sort puts its messages in order."""


_TIME = attrgetter("t_ns")
MERGE_WINDOW_NS = 1_000_000_000       # what a merge holds at once: a virtual second of messages


def merge_in_windows(sources: Iterable[Iterable[Message]], window_ns: int = MERGE_WINDOW_NS) -> Iterator[Message]:
    """``heapq.merge(*sources, key=t_ns)`` of sources each in time order: the messages of
    every source up to the window's end, in the sources' order, then one stable sort of
    them (ties in the sources' order, as the merge has them), so no heap step per message.
    :class:`OutOfOrder` for a source that goes back in time."""
    sources = [iter(source) for source in sources]
    heads = [next(source, None) for source in sources]     # each source's next message not yet taken
    while True:
        start = min((head.t_ns for head in heads if head is not None), default=None)
        if start is None:
            return
        end, batch = start + window_ns, []
        for k, source in enumerate(sources):
            head = heads[k]
            if head is None or head.t_ns >= end:
                continue
            batch.append(head)
            last, heads[k] = head.t_ns, None
            for msg in source:
                t = msg.t_ns
                if t < last:
                    raise OutOfOrder(f"{msg.topic} at {t} ns after {last} ns")
                last = t
                if t >= end:
                    heads[k] = msg
                    break
                batch.append(msg)
        batch.sort(key=_TIME)
        yield from batch
