"""Zenoh key expressions of a run: everything lives under ``axebot/<run-id>/``."""

from __future__ import annotations


def prefix(run_id: str) -> str:
    return f"axebot/{run_id}"


def alive(prefix_: str, role: str) -> str:
    """The liveliness tokens of ``role`` (``*``: of every role), to watch or ask for."""
    return f"{prefix_}/alive/{role}/*"


def alive_token(prefix_: str, role: str, session_id: str) -> str:
    """The liveliness token a process holds while it is ready: one key per Zenoh session,
    so a second session of the same role is a token of its own, never the same one (Zenoh
    tells a watcher a key is gone only when its last token goes)."""
    return f"{prefix_}/alive/{role}/{session_id}"


def alive_role(key: str) -> tuple[str, str]:
    """``(role, session id)`` of a liveliness token's key."""
    *_, role, session_id = str(key).split("/")
    return role, session_id


def grant(prefix_: str, role: str) -> str:
    return f"{prefix_}/{role}/grant"


def done(prefix_: str, role: str = "*") -> str:
    return f"{prefix_}/{role}/done"


def done_role(key: str) -> str:
    """The role whose ``done`` key this is."""
    parts = key.rsplit("/", 2)
    return parts[-2] if len(parts) == 3 and parts[-1] == "done" else ""


def status(prefix_: str, role: str = "*") -> str:
    return f"{prefix_}/{role}/status"


def external_input(prefix_: str, role: str) -> str:
    return f"{prefix_}/{role}/input"


def can_fault(prefix_: str) -> str:
    return f"{prefix_}/hub/can/fault"


def hold(prefix_: str) -> str:
    """Where a Python API client moves a held run on (``axebot.Network.run``)."""
    return f"{prefix_}/hub/hold"
