"""Robot K's part of a status snapshot, for the live views of one robot or a fleet.

The launcher's status feed asks as ``axebot status`` does without ``--robot``: robot 1 in
detail at the top, every node's own report under ``nodes`` and, for a fleet only, one
entry per robot under ``robots`` (``axebot.client.assemble_status``). The web view and
the terminal panel both pick a robot's facts out of it here, so the two agree on where
each fact comes from. Which nodes those are is the network's (the status's ``layout``,
``axebot.client.layout``); a status from before it had one is an AxeBot's.
"""

from __future__ import annotations

from typing import Any

from network import fleet

AXEBOT_LAYOUT = {"shared": ["plant"], "per_robot": ["psoc", "mbed", "netpc"], "firmware": "psoc", "agent": "netpc"}


def robot_numbers(status: dict[str, Any]) -> list[int]:
    """``[1]`` for one robot (or before the first status), ``[1, .., N]`` for a fleet."""
    entries = status.get("robots") or []
    return [e["robot"] for e in entries if isinstance(e, dict) and "robot" in e] or [1]


def layout(status: dict[str, Any]) -> dict[str, Any]:
    return status.get("layout") or AXEBOT_LAYOUT


def robot_status(status: dict[str, Any], k: int) -> dict[str, Any]:
    """Robot ``k``'s pose (ground truth), odometry and goal, its own nodes' reports under
    ``nodes`` by name ({} until one answers), the firmware's (the node reading the world)
    as ``firmware``, the goal node's as ``agent``, and its own CAN bus."""
    entry = next((e for e in status.get("robots") or [] if isinstance(e, dict) and e.get("robot") == k), None)
    if entry is None:
        entry = status if k == 1 else {}
    nodes = status.get("nodes", {})
    shape = layout(status)
    mine = {name: nodes.get(fleet.role(name, k), {}) for name in shape["per_robot"]}
    return {"robot": k, "ground_truth": entry.get("ground_truth"), "odometry": entry.get("odometry"),
            "goal": entry.get("goal"), "can": entry.get("can") or {}, "nodes": mine,
            "firmware": mine.get(shape["firmware"], {}), "agent": mine.get(shape["agent"], {})}


def robot_roles(status: dict[str, Any], k: int) -> list[str]:
    """Robot ``k``'s own nodes' roles."""
    return [fleet.role(name, k) for name in layout(status)["per_robot"]]


def health(status: dict[str, Any], role: str) -> str:
    """``lost`` (the hub saw it go), ``up`` (its liveliness token is there) or ``down``."""
    nodes = status.get("nodes", {})
    if role in (nodes.get("hub", {}).get("lost_nodes") or {}):
        return "lost"
    return "up" if nodes.get(role, {}).get("alive") else "down"


def mode_text(firmware: dict[str, Any]) -> str:
    """The firmware's mode, with the watchdog's or a stop's reason."""
    return (firmware.get("mode") or "-") + (f" ({firmware['stop_reason']})" if firmware.get("stop_reason") else "")
