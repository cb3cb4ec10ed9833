"""Robot K's part of a status snapshot, for the live views of one robot or a fleet.

The launcher's status feed asks as ``axebot status`` does without ``--robot``: robot 1 in
detail at the top, every node's own report under ``nodes`` and, for a fleet only, one
entry per robot under ``robots`` (``axebot.client.assemble_status``). The web view and
the terminal panel both pick a robot's facts out of it here, so the two agree on where
each fact comes from.
"""

from __future__ import annotations

from typing import Any

from network import fleet


def robot_numbers(status: dict[str, Any]) -> list[int]:
    """``[1]`` for one robot (or before the first status), ``[1, .., N]`` for a fleet."""
    entries = status.get("robots") or []
    return [e["robot"] for e in entries if isinstance(e, dict) and "robot" in e] or [1]


def robot_status(status: dict[str, Any], k: int) -> dict[str, Any]:
    """Robot ``k``'s pose (ground truth), odometry and goal, its three nodes' reports
    (``psoc``, ``mbed``, ``netpc``: {} until one answers) and its own CAN bus."""
    entry = next((e for e in status.get("robots") or [] if isinstance(e, dict) and e.get("robot") == k), None)
    if entry is None:
        entry = status if k == 1 else {}
    nodes = status.get("nodes", {})
    return {"robot": k, "ground_truth": entry.get("ground_truth"), "odometry": entry.get("odometry"),
            "goal": entry.get("goal"), "can": entry.get("can") or {},
            **{name: nodes.get(fleet.role(name, k), {}) for name in fleet.ROBOT_NODES}}


def health(status: dict[str, Any], role: str) -> str:
    """``lost`` (the hub saw it go), ``up`` (its liveliness token is there) or ``down``."""
    nodes = status.get("nodes", {})
    if role in (nodes.get("hub", {}).get("lost_nodes") or {}):
        return "lost"
    return "up" if nodes.get(role, {}).get("alive") else "down"


def mode_text(psoc: dict[str, Any]) -> str:
    """The PSoC's mode, with the watchdog's or a stop's reason."""
    return (psoc.get("mode") or "-") + (f" ({psoc['stop_reason']})" if psoc.get("stop_reason") else "")
