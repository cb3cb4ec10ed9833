"""A fleet: N robots of one network in one arena, each with its own per-robot nodes.

The scenario's ``[fleet]`` table (absent: one robot)::

    [fleet]
    robots = 2                                     # N, 1..MAX_ROBOTS
    start = [[-1.5, 0.5, 0.0], [1.5, 0.5, 3.1416]] # world pose (x m, y m, θ rad) of each at t = 0
    # and the keys the network's node types read (network/participant.py fleet_keys)

Robot 1 keeps the one-robot names (a node ``board`` has the role ``board``; files at the
top of the run directory), so a one-robot run is exactly what it always was. Robot K >= 2
has the role ``boardK`` and its files in ``<run>/robotK/``. A shared node (the world) is
one process for every robot. A ``[[mission]]`` step names its robot with ``robot = K``
(default 1).

:func:`robot_scenario` is the scenario as robot K's own nodes see it: its own mission
steps, and ``robot = {index, count, start}``, so the nodes need know nothing else of the fleet.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any, Callable

from network.errors import ConfigError
from network.scenario import check_keys, require_number

MAX_ROBOTS = 8
FLEET_KEYS = ("robots", "start")
ROW_SPACING_M = 0.5                         # default start poses: a row along x, centred on the origin


def robot_count(scenario: dict[str, Any]) -> int:
    table = _table(scenario)
    return int(require_number(table.get("robots", 1), "fleet.robots", integer=True, minimum=1, maximum=MAX_ROBOTS))


def start_poses(scenario: dict[str, Any]) -> list[tuple[float, float, float]]:
    """Each robot's world pose at t = 0: ``[fleet] start``, or a row 0.5 m apart (one robot: the origin)."""
    n = robot_count(scenario)
    given = _table(scenario).get("start")
    if given is None:
        return [(ROW_SPACING_M * (k - (n - 1) / 2), 0.0, 0.0) for k in range(n)]
    if not isinstance(given, list) or len(given) != n:
        raise ConfigError(f"fleet.start: expected {n} poses [x_m, y_m, theta_rad], one per robot")
    poses = []
    for k, pose in enumerate(given, 1):
        if not isinstance(pose, list) or len(pose) != 3:
            raise ConfigError(f"fleet.start[{k - 1}]: expected [x_m, y_m, theta_rad]")
        poses.append(tuple(float(require_number(v, f"fleet.start[{k - 1}][{i}]")) for i, v in enumerate(pose)))
    return poses


def check(scenario: dict[str, Any], node_keys: tuple[str, ...] = ()) -> None:
    """The [fleet] table (its own keys and ``node_keys``, those the network's node types
    read) and every mission step's robot, or a ConfigError naming the key."""
    table = _table(scenario)
    check_keys(table, (*FLEET_KEYS, *node_keys), "fleet")
    n = robot_count(scenario)
    start_poses(scenario)
    mission = scenario.get("mission", [])
    for i, step in enumerate(mission if isinstance(mission, list) else []):
        if isinstance(step, dict) and "robot" in step:
            require_number(step["robot"], f"mission[{i}].robot", integer=True, minimum=1, maximum=n)


def with_robots(scenario: dict[str, Any], n: int) -> dict[str, Any]:
    """``axebot up --robots N``: the scenario with a fleet of N (start poses then default
    unless the scenario gives N of them)."""
    out = copy.deepcopy(scenario)
    table = out.setdefault("fleet", {})
    if not isinstance(table, dict):
        raise ConfigError("fleet: expected a table")
    if table.get("robots", 1) != n and isinstance(table.get("start"), list) and len(table["start"]) != n:
        del table["start"]
    table["robots"] = n
    return out


def role(name: str, robot: int) -> str:
    """Robot ``robot``'s node ``name``: ``name`` itself for robot 1, ``name2`` for robot 2."""
    return name if robot == 1 else f"{name}{robot}"


def robot_dir(run_dir: Path, robot: int) -> Path:
    """Where robot ``robot``'s nodes write their files."""
    return Path(run_dir) if robot == 1 else Path(run_dir) / f"robot{robot}"


def robot_scenario(scenario: dict[str, Any], robot: int) -> dict[str, Any]:
    """The scenario as robot ``robot``'s own nodes see it (see the module doc)."""
    out = copy.deepcopy(scenario)
    mission = out.get("mission", [])
    if isinstance(mission, list):
        mine = []
        for step in mission:
            if isinstance(step, dict) and step.get("robot", 1) == robot:
                mine.append({k: v for k, v in step.items() if k != "robot"})
            elif not isinstance(step, dict):
                mine.append(step)            # the mission parser names what is wrong with it
        out["mission"] = mine
    out["robot"] = {"index": robot, "count": robot_count(scenario), "start": list(start_poses(scenario)[robot - 1])}
    return out


def _table(scenario: dict[str, Any]) -> dict[str, Any]:
    table = scenario.get("fleet", {})
    if not isinstance(table, dict):
        raise ConfigError("fleet: expected a table")
    return table


def build_node(factory: Callable[..., Any], name: str, scenario: dict[str, Any], run_dir: Path | None,
               robot: int) -> Any:
    """Robot ``robot``'s ``name`` node (a participant), made by ``factory(scenario=, run_dir=)``
    from its view of the scenario, writing into its own directory, under its fleet role."""
    node = factory(scenario=robot_scenario(scenario, robot),
                   run_dir=None if run_dir is None else robot_dir(run_dir, robot))
    node.role = role(name, robot)
    return node


def run_root(files_dir: Path, scenario: dict[str, Any]) -> Path:
    """The run directory, from the directory a node of ``scenario``'s robot writes into."""
    robot = scenario.get("robot", {}).get("index", 1) if isinstance(scenario.get("robot"), dict) else 1
    return Path(files_dir) if robot == 1 else Path(files_dir).parent
