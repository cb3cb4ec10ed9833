"""``axebot goal`` and ``axebot status``: a user's commands to a live run.

Both talk only to the run's hub endpoint (a Zenoh client on 127.0.0.1). A goal
goes to the NetPC node, which sends it down the real path; status gathers what
each process reports about itself plus who is alive.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import msgpack
import zenoh

from network import keys, runs, zenoh_config
from network.errors import UserError
from nodes.netpc.goals import validate_goal

QUERY_TIMEOUT_S = 5.0
ROLES = ("hub", "plant", "psoc", "mbed", "netpc")


def register(subparsers: argparse._SubParsersAction) -> None:
    g = subparsers.add_parser("goal", help="send a point-stabilisation goal from the NetPC node",
                              description="Drive the robot to (x, y, theta) in the world frame.")
    g.add_argument("x", help="metres")
    g.add_argument("y", help="metres")
    g.add_argument("theta", help="radians")
    g.add_argument("--run-dir", type=Path, default=None)
    g.set_defaults(func=run_goal)
    s = subparsers.add_parser("status", help="pose, node health and bus load of the live run")
    s.add_argument("--json", action="store_true", help="one JSON object")
    s.add_argument("--run-dir", type=Path, default=None)
    s.set_defaults(func=run_status)


def parse_number(text: str, label: str, unit: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise UserError(f"goal {label}={text!r}: coordinates must be finite numbers in {unit}") from None


def run_goal(args: argparse.Namespace) -> int:
    goal = validate_goal(parse_number(args.x, "x", "m"), parse_number(args.y, "y", "m"),
                         parse_number(args.theta, "theta", "rad"))
    info = runs.find_live_run(args.run_dir)
    request = {"cmd": "goal", "x_m": goal[0], "y_m": goal[1], "theta_rad": goal[2]}
    with zenoh.open(zenoh_config.client_config(info.router)) as session:
        replies = _get(session, keys.external_input(info.key_prefix, "netpc"), msgpack.packb(request))
    if not replies:
        raise UserError(f"run {info.run_id}: the NetPC node did not answer within {QUERY_TIMEOUT_S:.0f} s")
    answer = next(iter(replies.values()))
    if not answer.get("ok"):
        raise UserError(f"the NetPC node refused the goal: {answer.get('error')}")
    print(f"goal x={goal[0]:g} m, y={goal[1]:g} m, theta={goal[2]:g} rad sent by the NetPC node "
          f"at t={answer['t_virtual_ns'] / 1e9:.3f} s (run {info.run_id})")
    return 0


def _get(session: zenoh.Session, selector: str, payload: bytes | None = None) -> dict[str, Any]:
    answers = {}
    for reply in session.get(selector, payload=payload, timeout=QUERY_TIMEOUT_S):
        if reply.ok is not None:
            answers[str(reply.ok.key_expr)] = json.loads(reply.ok.payload.to_bytes())
    return answers


def collect_status(info: runs.RunInfo) -> dict[str, Any]:
    with zenoh.open(zenoh_config.client_config(info.router)) as session:
        alive = {str(r.ok.key_expr).rsplit("/", 1)[-1]
                 for r in session.liveliness().get(keys.alive(info.key_prefix, "*"), timeout=QUERY_TIMEOUT_S)
                 if r.ok is not None}
        reports = {key.split("/")[-2]: value for key, value in _get(session, keys.status(info.key_prefix)).items()}
    return assemble_status(info, alive, reports)


def assemble_status(info: runs.RunInfo, alive: set[str], reports: dict[str, Any]) -> dict[str, Any]:
    hub = reports.get("hub", {})
    plant = reports.get("plant", {})
    netpc = reports.get("netpc", {})
    return {
        "run_id": info.run_id,
        "run_dir": str(info.run_dir),
        "scenario": info.data.get("scenario"),
        "t_virtual_s": hub.get("t_virtual_s"),
        "ground_truth": _pose(plant.get("ground_truth")),
        "odometry": _pose(netpc.get("odometry")),
        "goal": netpc.get("goal"),
        "can": hub.get("can"),
        "socketcand": hub.get("socketcand"),
        "uart_pty": info.data.get("uart_pty"),
        "nodes": {role: {"alive": role in alive, **reports.get(role, {})} for role in ROLES},
    }


def _pose(pose: dict[str, Any] | None) -> dict[str, Any] | None:
    if pose is None:
        return None
    return {k: pose[k] for k in ("x_m", "y_m", "theta_rad")}


def run_status(args: argparse.Namespace) -> int:
    status = collect_status(runs.find_live_run(args.run_dir))
    if args.json:
        print(json.dumps(status, sort_keys=True))
    else:
        print(format_status(status))
    return 0


def _fmt_pose(pose: dict[str, Any] | None) -> str:
    if pose is None:
        return "(not reported yet)"
    return f"x={pose['x_m']:+.3f} m  y={pose['y_m']:+.3f} m  theta={pose['theta_rad']:+.3f} rad"


def format_status(status: dict[str, Any]) -> str:
    t = status["t_virtual_s"]
    lines = [f"run {status['run_id']} ({status['scenario']})  t = {'?' if t is None else f'{t:.3f}'} s virtual",
             f"  ground truth  {_fmt_pose(status['ground_truth'])}",
             f"  odometry      {_fmt_pose(status['odometry'])}"]
    if status.get("goal"):
        lines.append(f"  goal          {_fmt_pose(status['goal'])}")
    can = status.get("can") or {}
    if can:
        load = can.get("bus_load") or {}
        lines.append(f"  CAN bus       load {load.get('last_second', 0) * 100:.1f} % (last second), "
                     f"{can.get('frames', '?')} frames, {can.get('errors', 0)} errors")
    hub = status["nodes"].get("hub", {})
    if "real_time_factor" in hub:
        lines.append(f"  pacing        speed {hub.get('speed')}, real-time factor {hub['real_time_factor']}, "
                     f"lag {hub.get('lag_ms')} ms")
    lines.append("  nodes         " + "  ".join(
        f"{role}:{'up' if n['alive'] else 'DOWN'}" for role, n in status["nodes"].items()))
    return "\n".join(lines)
