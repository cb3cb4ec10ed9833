"""Node type ``diffbot-world``: the world of one or more diffbots, passive and shared.

It never sends by itself. Every signal names its robot k (1-based), as the media tag it:

* ``[pin, duty, k]``: robot k's motor board drives ``pwm_left`` or ``pwm_right`` with a
  signed duty in [-1, 1] (the H-bridge's average voltage is duty times the supply);
* ``[READ, None, k]``: robot k's board is about to read its encoders at that instant; the
  world integrates to it and answers ``[READING, {"encoders": [left, right]}, k]``.

Anything else is counted and dropped. Each robot's ground truth goes to
``ground_truth.csv`` in its own directory (``network.fleet.robot_dir``) every 10 ms.
The robots of a fleet do not collide (there is no contact model here).
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

from network.fleet import robot_dir, start_poses
from network.participant import Participant, RecordFile, run_file
from network.window import READ, READING, SIGNAL, Envelope, Step
from plant.diffbot.model import DiffDrive, DiffDriveParams
from network import run_files

SAMPLE_NS = 10_000_000
TRUTH_COLUMNS = ("t_ns", "x_m", "y_m", "theta_rad", "v_mps", "omega_radps", "left_radps", "right_radps",
                 "duty_left", "duty_right")
PINS = ("pwm_left", "pwm_right")


class DiffbotWorld(Participant):
    """The diffbots' physics between their motor boards' pins (see the module doc)."""

    role = "world"
    passive = True
    scenario_sections = ("diffbot",)

    @classmethod
    def check_scenario(cls, scenario: dict[str, Any]) -> None:
        DiffDriveParams.from_scenario(scenario)

    def __init__(self, scenario: dict[str, Any], run_dir: Path | None) -> None:
        params = DiffDriveParams.from_scenario(scenario)
        self.robots = [DiffDrive(params, start) for start in start_poses(scenario)]
        self.t_ns = 0
        self._next_sample_ns = 0
        self._files = [RecordFile(run_file(robot_dir(run_dir, k), run_files.GROUND_TRUTH))
                       for k in range(1, len(self.robots) + 1)] if run_dir else []
        self._csvs = [csv.writer(f.file, lineterminator="\n") for f in self._files]
        for writer in self._csvs:
            writer.writerow(TRUTH_COLUMNS)
        self.ignored_signals = 0

    def advance(self, t_start_ns: int, t_end_ns: int, inbox: list[Envelope]) -> Step:
        outbox = []
        for env in inbox:
            signal = self._decode(env)
            if signal is None:
                continue
            self._run_to(env.t_ns)
            name, value, k = signal
            robot = self.robots[k - 1]
            if name == READ:
                outbox.append(Envelope(env.t_ns, SIGNAL, [READING, {"encoders": robot.encoder_counts()}, k]))
            else:
                try:
                    robot.set_duty(PINS.index(name), value)
                except ValueError as err:
                    self._drop(env.t_ns, f"{name} of robot {k} ignored: {err}")
        self._run_to(t_end_ns)
        return Step(outbox, t_end_ns)

    def _decode(self, env: Envelope) -> tuple[str, Any, int] | None:
        payload = env.payload
        if env.kind != SIGNAL or not isinstance(payload, (list, tuple)) or len(payload) != 3:
            return self._drop(env.t_ns, f"a {env.kind} envelope on the world's pins: expected [name, value, robot]")
        name, value, k = payload
        if isinstance(k, bool) or not isinstance(k, int) or not 1 <= k <= len(self.robots):
            return self._drop(env.t_ns, f"signal for robot {k!r:.20}: the world has robots 1..{len(self.robots)}")
        if name != READ and name not in PINS:
            return self._drop(env.t_ns, f"unknown signal {name!r:.40}")
        return name, value, k

    def _drop(self, t_ns: Any, reason: str) -> None:
        self.ignored_signals += 1
        self.malformed.drop("signal", t_ns, reason)

    def _run_to(self, t_ns: Any) -> None:
        if not isinstance(t_ns, int) or t_ns < self.t_ns:
            return
        while self._next_sample_ns <= t_ns:
            for robot in self.robots:
                robot.advance_to(self._next_sample_ns)
            self._record()
            self._next_sample_ns += SAMPLE_NS
        for robot in self.robots:
            robot.advance_to(t_ns)
        self.t_ns = t_ns

    def _record(self) -> None:
        for robot, writer, file in zip(self.robots, self._csvs, self._files):
            values = (*robot.pose(), robot.v, robot.w, *robot.wheel_speeds())
            writer.writerow((robot.t_ns, *(f"{v:.6f}" for v in values), *(f"{d:.4f}" for d in robot.duty)))
            file.written(robot.t_ns)

    def status(self) -> dict[str, Any]:
        out = {"t_virtual_s": self.t_ns / 1e9, "ground_truth": _ground_truth(self.robots[0]),
               "ignored_signals": self.ignored_signals}
        if len(self.robots) > 1:
            out["robots"] = [{"robot": k, "ground_truth": _ground_truth(r)} for k, r in enumerate(self.robots, 1)]
        return out

    def close(self) -> None:
        for file in self._files:
            file.close()


def _ground_truth(robot: DiffDrive) -> dict[str, float]:
    x, y, theta = robot.pose()
    left, right = robot.wheel_speeds()
    return {"x_m": x, "y_m": y, "theta_rad": theta, "v_mps": robot.v, "omega_radps": robot.w,
            "wheel_radps": [left, right]}
