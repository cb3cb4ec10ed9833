"""The files of a run directory by name, and the readers of the hub's own: one place for
every name a process writes and a tool reads (docs/design.md §6 says what each holds).

The launcher's and the hub's: ``run.json`` (``network/runs.py``), ``scenario.json`` and
``network.json`` (what every process of the run reads), ``hub_stats.json``,
``failure.json``, ``inputs.jsonl`` and each CAN bus's ``can.log``. What a network's world
node and its goal node write, by convention, so the summary and the views find them in
any network: ``ground_truth.csv`` (the world's pose of each robot: ``t_ns, x_m, y_m,
theta_rad, ...``) and ``telemetry.csv`` (the goal node's odometry: ``t_ns, odom_x_m,
odom_y_m, odom_theta_rad, ...``). The recording: ``run.mcap``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

RUN = "run.json"
SCENARIO = "scenario.json"
NETWORK = "network.json"
HUB_STATS = "hub_stats.json"
FAILURE = "failure.json"
INPUTS = "inputs.jsonl"
CAN_LOG = "can.log"
GROUND_TRUTH = "ground_truth.csv"
TELEMETRY = "telemetry.csv"
RECORDING = "run.mcap"


def read_scenario(run_dir: Path) -> dict[str, Any]:
    """The merged scenario the run was started with."""
    return json.loads((Path(run_dir) / SCENARIO).read_text())


def read_json(run_dir: Path, name: str) -> dict[str, Any] | None:
    """One of the run's JSON files (``hub_stats.json``, ``failure.json``), or None if it is
    not there or not a JSON object (a run that has not ended, a node that did not fail)."""
    try:
        data = json.loads((Path(run_dir) / name).read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None
