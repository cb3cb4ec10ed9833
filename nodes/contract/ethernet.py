"""Messages on the NetPC ⇄ mbed Ethernet link: msgpack maps with a versioned schema.

Every message is ``{"v": SCHEMA_VERSION, "type": <type>, <fields>}``. Both ends
validate: a sender cannot emit a malformed message, and a receiver counts and
drops what does not decode instead of crashing on it.
"""

from __future__ import annotations

import math
from typing import Any

import msgpack

SCHEMA_VERSION = 1

_NUM = (int, float)


class ListOf:
    """A list field: exactly ``length`` items of ``types``."""

    def __init__(self, types: tuple[type, ...], length: int) -> None:
        self.types, self.length = types, length


# type -> {field: allowed python types, or a ListOf}
SCHEMAS: dict[str, dict[str, tuple[type, ...]]] = {
    # NetPC -> mbed
    "goal": {"x_m": _NUM, "y_m": _NUM, "theta_rad": _NUM, "seq": (int,)},
    "stop": {"seq": (int,)},
    "trajectory": {"radius_m": _NUM, "omega_radps": _NUM, "theta_rad": _NUM, "seq": (int,)},
    "gains": {"kp": _NUM, "ki": _NUM, "wheel_kp": _NUM, "wheel_ki": _NUM, "seq": (int,)},
    # mbed -> NetPC
    "odometry": {"x_m": _NUM, "y_m": _NUM, "theta_rad": _NUM, "seq": (int,), "t_can_ns": (int,)},
    "wheel_speeds": {"wheel_radps": ListOf(_NUM, 3), "t_can_ns": (int,)},
    "psoc_status": {"signals": (dict,), "t_can_ns": (int,)},
    "ranges": {"raw": ListOf((int,), 8), "t_can_ns": (int,)},
    "compass_accel": {"bearing_deg": _NUM, "accel_g": ListOf(_NUM, 2), "compass_ok": (int,), "t_can_ns": (int,)},
    "task_stats": {"task": (int,), "releases": (int,), "max_response_us": _NUM, "deadline_misses": (int,),
                   "lost_releases": (int,), "t_can_ns": (int,)},
    "mbed_heartbeat": {"counter": (int,), "can_frames_bridged": (int,), "can_frames_rejected": (int,),
                       "eth_rejected": (int,)},
}


class SchemaError(ValueError):
    pass


def encode(msg_type: str, **fields: Any) -> bytes:
    message = {"v": SCHEMA_VERSION, "type": msg_type, **fields}
    validate(message)
    return msgpack.packb(message)


def decode(data: bytes) -> dict[str, Any]:
    try:
        message = msgpack.unpackb(data)
    except Exception as err:  # msgpack raises several types for garbage
        raise SchemaError(f"not msgpack: {err}") from None
    validate(message)
    return message


def validate(message: Any) -> None:
    if not isinstance(message, dict):
        raise SchemaError("message is not a map")
    if message.get("v") != SCHEMA_VERSION:
        raise SchemaError(f"schema version {message.get('v')!r}, expected {SCHEMA_VERSION}")
    msg_type = message.get("type")
    schema = SCHEMAS.get(msg_type) if isinstance(msg_type, str) else None
    if schema is None:
        raise SchemaError(f"unknown message type {msg_type!r}")
    fields = set(message) - {"v", "type"}
    if fields != set(schema):
        raise SchemaError(f"{msg_type}: fields {sorted(map(str, fields))}, expected {sorted(schema)}")
    for name, spec in schema.items():
        value = message[name]
        if isinstance(spec, ListOf):
            if not isinstance(value, list) or len(value) != spec.length:
                raise SchemaError(f"{msg_type}.{name}: expected a list of {spec.length}")
            for item in value:
                _check_scalar(item, spec.types, f"{msg_type}.{name}")
        else:
            _check_scalar(value, spec, f"{msg_type}.{name}")


def _check_scalar(value: Any, types: tuple[type, ...], where: str) -> None:
    if isinstance(value, bool) or not isinstance(value, types):
        raise SchemaError(f"{where}: bad type {type(value).__name__}")
    if isinstance(value, float) and not math.isfinite(value):
        raise SchemaError(f"{where}: not finite")
