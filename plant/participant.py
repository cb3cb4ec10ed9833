"""The plant as a participant: the world's physics between the PSoCs' pins, one process
for every robot of the fleet (network/fleet.py).

The plant never sends by itself. Every signal names its robot k (1-based):

* ``Envelope(t, "sig", [name, value, k])``: a pin change of robot k's PSoC (``bridge``,
  ``gp2d02_start``, ``cmps03_write``), applied at its own instant;
* ``Envelope(t, "sig", [READ, None, k])``: robot k's PSoC is about to read its inputs
  at t (the hub puts it after that instant's pin changes). The plant integrates the world
  to t and answers ``Envelope(t, "sig", [READING, frame, k])`` with robot k's sensor frame
  (encoder counts, accelerometer volts, compass registers, latched GP2D02 bytes), so the
  read sees the robot at its own instant. Requests of one instant are answered in the order
  they came.

Anything else is counted and dropped. Each robot's ground truth is written to
``ground_truth.csv`` in its own directory (``network.fleet.robot_dir``) every ``SAMPLE_NS``.
A fleet's plant also writes ``fleet.json`` at the top of the run directory when it
closes: each robot's ``robot_contacts``, the robot–robot contact resolutions it took part
in (``World.robot_contacts``), which the 10 ms ground truth cannot give: a touch may
start and end between two of its rows.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

from network.fleet import robot_dir
from network.participant import Participant, RecordFile, run_file
from network.rounding import rounded
from network.scenario import section
from network.window import READ, READING, SIGNAL, Envelope, Step
from plant.model import Plant
from plant.world import World
from network import run_files

SAMPLE_NS = 10_000_000
TRUTH_COLUMNS = ("t_ns", "x_m", "y_m", "theta_rad", "u_mps", "v_mps", "omega_radps",
                 "wheel1_radps", "wheel2_radps", "wheel3_radps")
PIN_SIGNALS = ("bridge", "gp2d02_start", "cmps03_write")
FLEET_FILE = "fleet.json"


def make_world(scenario: dict[str, Any]) -> World:
    return World.from_scenario(scenario, seed=int(section(scenario, "run").get("seed", 1)))


class PlantNode(Participant):
    """Node type ``axebot-plant``: the world of one or more AxeBots (passive, shared)."""

    role = "plant"
    passive = True
    scenario_sections = ("plant",)

    def __init__(self, scenario: dict[str, Any], run_dir: Path | None) -> None:
        self.world = make_world(scenario)
        self._run_dir = run_dir
        self._next_sample_ns = 0
        self._files = [RecordFile(run_file(robot_dir(run_dir, k), run_files.GROUND_TRUTH))
                       for k in range(1, len(self.world) + 1)] if run_dir else []
        self._csvs = [csv.writer(f.file, lineterminator="\n") for f in self._files]
        for writer in self._csvs:
            writer.writerow(TRUTH_COLUMNS)
        self.ignored_signals = 0

    @property
    def plant(self) -> Plant:
        """Robot 1, the robot of a one-robot run."""
        return self.world.robots[0]

    def advance(self, t_start_ns: int, t_end_ns: int, inbox: list[Envelope]) -> Step:
        """The inbox may hold pin changes and sample requests at ``t_end_ns`` itself: they
        came before the read."""
        outbox = []
        for env in inbox:
            self._run_to(env.t_ns)
            signal = self._decode(env)
            if signal is None:
                continue
            name, value, k = signal
            if name == READ:
                outbox.append(Envelope(env.t_ns, SIGNAL, [READING, self.sensor_frame(k), k]))
            else:
                self._apply(env.t_ns, name, value, k)
        self._run_to(t_end_ns)
        return Step(outbox, t_end_ns)

    def _decode(self, env: Envelope) -> tuple[str, Any, int] | None:
        """(name, value, robot) of a well-formed signal; anything else is counted and dropped."""
        payload = env.payload
        if env.kind != SIGNAL or not isinstance(payload, (list, tuple)) or len(payload) != 3:
            return self._drop(env.t_ns, f"a {env.kind} envelope on the plant's pins: expected [name, value, robot]")
        name, value, k = payload
        if isinstance(k, bool) or not isinstance(k, int) or not 1 <= k <= len(self.world):
            return self._drop(env.t_ns, f"signal for robot {k!r:.20}: the world has robots 1..{len(self.world)}")
        if name == READ and value is not None:
            return self._drop(env.t_ns, f"sample request with a value {value!r:.40}: expected None")
        if name != READ and name not in PIN_SIGNALS:
            return self._drop(env.t_ns, f"unknown signal {name!r:.40}")
        return name, value, k

    def _drop(self, t_ns: int, reason: str) -> None:
        self.ignored_signals += 1
        self.malformed.drop("signal", t_ns, reason)

    def _run_to(self, t_ns: int) -> None:
        while self._next_sample_ns <= t_ns:
            self.world.advance_to(self._next_sample_ns)
            self._record()
            self._next_sample_ns += SAMPLE_NS
        self.world.advance_to(t_ns)

    def _apply(self, t_ns: int, name: str, value: Any, k: int) -> None:
        """One pin change of robot k's PSoC; a malformed value is counted and ignored."""
        plant = self.world.robot(k)
        try:
            if name == "bridge":
                wheel, duty, direction, brake = value
                plant.set_bridge(wheel, duty, direction, brake)
            elif name == "gp2d02_start":
                # all eight Vin inputs share one PSoC pin: every sensor starts at once
                for i in (range(8) if value == "all" else (value,)):
                    plant.gp2d02_latch(i, t_ns)
            else:
                plant.cmps03_write(*value)
        except (ValueError, TypeError) as err:
            self._drop(t_ns, f"signal {name!r:.40} for robot {k} ignored: {err}")

    def sensor_frame(self, k: int = 1) -> dict[str, Any]:
        p = self.world.robot(k)
        return {"encoders": list(p.encoder_counts()), "accel_v": list(p.accelerometer_volts()),
                "cmps03": p.cmps03_registers(), "gp2d02": [p.gp2d02_value(i) for i in range(8)]}

    def _record(self) -> None:
        for p, writer, file in zip(self.world.robots, self._csvs, self._files):
            values = (*p.pose(), *p.body_velocity(), *p.wheel_speeds())
            writer.writerow((p.t_ns, *(f"{v:.6f}" for v in values)))
            file.written(p.t_ns)

    def status(self) -> dict[str, Any]:
        out = {"t_virtual_s": self.world.t_ns / 1e9,
               "ground_truth": _ground_truth(self.plant),
               "ignored_signals": self.ignored_signals,
               "state": self.plant.state_dict()}
        if len(self.world) > 1:
            out["robots"] = [{"robot": k, "ground_truth": _ground_truth(p), "state": p.state_dict(),
                              "robot_contacts": n}
                             for k, (p, n) in enumerate(zip(self.world.robots, self.world.robot_contacts), 1)]
        return out

    def close(self) -> None:
        for file in self._files:
            file.close()
        if self._run_dir is not None and len(self.world) > 1:
            # only a fleet's: a one-robot run directory keeps exactly the files it always had
            record = {"t_virtual_s": self.world.t_ns / 1e9,
                      "robots": [{"robot": k, "robot_contacts": n}
                                 for k, n in enumerate(self.world.robot_contacts, 1)]}
            Path(self._run_dir, FLEET_FILE).write_text(json.dumps(rounded(record), indent=2, sort_keys=True) + "\n")


def _ground_truth(p: Plant) -> dict[str, float]:
    x, y, theta = p.pose()
    return {"x_m": x, "y_m": y, "theta_rad": theta}
