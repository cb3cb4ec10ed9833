"""The NetPC's record of what the robot reported: ``telemetry.csv`` in the run."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

from network.participant import RecordFile

COLUMNS = ("t_ns", "odom_x_m", "odom_y_m", "odom_theta_rad", "odom_seq", "t_can_ns",
           "wheel1_radps", "wheel2_radps", "wheel3_radps")


class TelemetryLog:
    def __init__(self, path: Path) -> None:
        self._file = RecordFile(path)
        self._writer = csv.writer(self._file.file, lineterminator="\n")
        self._writer.writerow(COLUMNS)
        self.wheels = (0.0, 0.0, 0.0)

    def odometry(self, t_ns: int, msg: dict[str, Any]) -> None:
        self._writer.writerow((t_ns, f"{msg['x_m']:.3f}", f"{msg['y_m']:.3f}", f"{msg['theta_rad']:.3f}",
                               msg["seq"], msg["t_can_ns"], *(f"{w:.2f}" for w in self.wheels)))
        self._file.written(t_ns)

    def close(self) -> None:
        self._file.close()
