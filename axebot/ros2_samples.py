"""What the ROS 2 bridge and the rosbag2 export publish, read from a run's own files.

No ROS here: plain values in REP 103 units (m, rad, m/s, rad/s, m/s²), each stamped with
the virtual instant it belongs to, in the order of those instants within one poll. The
files are the run's record (``docs/design.md``): the plant's ``ground_truth.csv``, the
goal node's ``telemetry.csv`` (its odometry, in each robot's odom frame here, stamped with the instant the odometry frame
was on the CAN bus) and the robot's ``can.log``, whose frames are decoded by the run's DBC
(the measured wheel speeds, the eight GP2D02 bytes, the compass bearing and the
accelerometer, at the instants the PSoC sent them). Both the live bridge and the export
read them through :class:`RunSamples`, so a bag holds what a live subscriber saw.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

from axebot.foxglove_stream import CsvTable, TextLines, run_epoch_ns, ns_of_decimal, parse_candump, run_codec
from network import fleet, run_files
from network.can.dbc import FrameError
from nodes.netpc.frames import OdometryFrame
from plant import kinematics, params as plant_params
from plant.sensors.accelerometer import STANDARD_GRAVITY
from plant.sensors.gp2d02 import distance_cm

# the CAN bus's quantisation (nodes/contract/axebot.dbc): accel 0.001 g, bearing 0.1°
ACCEL_STEP_G = 0.001
# an axis the two-axis accelerometer does not measure: a variance no filter will trust
UNMEASURED_VARIANCE = 1.0e6


class Clock(NamedTuple):
    t_ns: int


class Pose(NamedTuple):
    """A planar pose and its body-frame velocity (u forward, v left, omega counter-clockwise)."""
    t_ns: int
    robot: int
    source: str              # "odom" (the goal node's odometry) or "ground_truth" (the plant)
    x: float
    y: float
    theta: float
    u: float
    v: float
    omega: float


class Wheels(NamedTuple):
    t_ns: int
    robot: int
    speeds: tuple[float, float, float]       # rad/s, measured by the PSoC (WheelSpeeds)


class Ranges(NamedTuple):
    t_ns: int
    robot: int
    metres: tuple[float, ...]                # +inf: no target read (REP 117)


class Inertial(NamedTuple):
    t_ns: int
    robot: int
    yaw: float | None                        # from the compass bearing; None when it reports no bearing
    ax: float                                # m/s², body frame
    ay: float


@dataclass(frozen=True)
class Sensors:
    """The plant's description of the robot's sensors, as the messages state them."""
    mount_angles: tuple[float, ...]          # rad, GP2D02 k along body +x rotated counter-clockwise
    rim_radius: float                        # m: where the rangers sit
    range_min: float                         # m: the fold of the GP2D02 curve (nearer reads as farther)
    range_max: float                         # m: the far end of the curve the bytes are read back through
    north_bearing_deg: float                 # the bearing the compass reads at theta = 0
    yaw_variance: float                      # rad²: the compass's fixed offset, noise and resolution
    accel_variance: float                    # (m/s²)²: the accelerometer's noise and the bus's step
    walls: tuple                             # the arena's polygons, metres in the world frame

    @classmethod
    def of(cls, plant: plant_params.PlantParams) -> "Sensors":
        c, a, g = plant.cmps03, plant.accelerometer, plant.gp2d02
        yaw_deg2 = c.offset_deg ** 2 + c.noise_deg ** 2 + c.resolution_deg ** 2 / 12.0
        accel_g2 = a.noise_g ** 2 + ACCEL_STEP_G ** 2 / 12.0
        return cls(tuple(math.radians(d) for d in g.mount_angles_deg), plant.body.rim_radius,
                   g.fold_distance_cm / 100.0, g.far_distance_cm / 100.0, c.north_bearing_deg,
                   math.radians(1.0) ** 2 * yaw_deg2, accel_g2 * STANDARD_GRAVITY ** 2, tuple(plant.arena.walls))


Sample = Clock | Pose | Wheels | Ranges | Inertial


class _RobotFiles:
    def __init__(self, run_dir: Path, k: int) -> None:
        d = fleet.robot_dir(run_dir, k)
        self.k = k
        self.truth = CsvTable(d / run_files.GROUND_TRUTH)
        self.telemetry = CsvTable(d / run_files.TELEMETRY)
        self.can = TextLines(d / run_files.CAN_LOG)


class RunSamples:
    """The samples of one run directory; :meth:`poll` returns what its files have gained.

    ``from_end``: start at the files' present end (a bridge attaching to a run under way,
    or started again), so its clock goes on from the run's present instead of replaying
    the past."""

    def __init__(self, run_dir: Path, from_end: bool = False) -> None:
        self.run_dir = Path(run_dir)
        scenario = run_files.read_scenario(self.run_dir)
        self.robots = fleet.robot_count(scenario)
        self.plant = plant_params.read(scenario["plant"])
        self.sensors = Sensors.of(self.plant)
        self.codec = run_codec(self.run_dir)
        self.can_epoch_ns = run_epoch_ns(scenario)
        self.files = [_RobotFiles(self.run_dir, k) for k in range(1, self.robots + 1)]
        # each robot's odom frame is the world pose it started at (REP 105: where odometry began)
        self.odom_frames = [OdometryFrame(start) for start in fleet.start_poses(scenario)]
        self.clock_ns = -1
        if from_end:
            for f in self.files:           # from the end back to its last newline, nothing before
                f.truth.skip_to_end(), f.telemetry.skip_to_end(), f.can.skip_to_end()

    def poll(self, final: bool = False) -> list[Sample]:
        out: list[Sample] = []
        for f in self.files:
            for row in f.truth.rows(final):
                t = int(row["t_ns"])
                if f.k == 1 and t > self.clock_ns:
                    self.clock_ns = t
                    out.append(Clock(t))
                out.append(Pose(t, f.k, "ground_truth", row["x_m"], row["y_m"], row["theta_rad"],
                                row["u_mps"], row["v_mps"], row["omega_radps"]))
            for row in f.telemetry.rows(final):
                out.append(self._odometry(f.k, row))
            for line in f.can.read(final):
                sample = self._frame(f.k, line)
                if sample is not None:
                    out.append(sample)
        # the clock first at each instant: a node on sim time has reached it when the data comes
        out.sort(key=lambda s: (s.t_ns, not isinstance(s, Clock)))
        return out

    def _odometry(self, k: int, row: dict[str, float]) -> Pose:
        t = int(row.get("t_can_ns", row["t_ns"]))
        speeds = tuple(row.get(f"wheel{i}_radps", 0.0) for i in (1, 2, 3))
        u, v, omega = self.body_velocity(speeds)
        # telemetry.csv has it in the world frame (nodes/netpc/frames.py); odom is the start's
        x, y, theta = self.odom_frames[k - 1].to_odometry((row["odom_x_m"], row["odom_y_m"], row["odom_theta_rad"]))
        return Pose(t, k, "odom", x, y, theta, u, v, omega)

    def body_velocity(self, speeds: tuple[float, ...]) -> tuple[float, float, float]:
        """The body frame's (u, v, omega) the wheel speeds stand for (the paper's Eq. 2 at theta = 0)."""
        r = self.plant.wheel.radius
        return kinematics.world_velocity_from_rims(0.0, self.plant.body.wheel_distance,
                                                   tuple(r * s for s in speeds))

    def _frame(self, k: int, line: str) -> Sample | None:
        parsed = parse_candump(line)
        if parsed is None:
            return None
        stamp, msg = parsed
        try:
            name, signals = self.codec.decode(msg)
        except FrameError:
            return None
        t = ns_of_decimal(stamp) - self.can_epoch_ns
        if name == "WheelSpeeds":
            return Wheels(t, k, tuple(float(signals[f"wheel{i}"]) for i in (1, 2, 3)))
        if name == "Ranges":
            g = self.plant.gp2d02
            metres = []
            for i in range(len(self.sensors.mount_angles)):
                cm = distance_cm(int(signals[f"range{i + 1}"]), g)
                metres.append(math.inf if cm is None else cm / 100.0)
            return Ranges(t, k, tuple(metres))
        if name == "CompassAccel":
            yaw = None
            if int(signals["compass_ok"]):
                yaw = math.remainder(math.radians(self.sensors.north_bearing_deg - float(signals["bearing"])),
                                     math.tau)
            return Inertial(t, k, yaw, float(signals["accel_x"]) * STANDARD_GRAVITY,
                            float(signals["accel_y"]) * STANDARD_GRAVITY)
        return None
