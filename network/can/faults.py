"""CAN fault descriptions: the scenario's ``[can.faults]`` table and run-time injections.

Scenario form (every key optional)::

    [can.faults]
    bit_error_rate = 1e-5      # probability that any one bus bit is flipped (seeded)
    drop_acks = 0.0            # probability that no receiver drives the ACK slot
    babbling = [{node = "babbler", id = 0x000, dlc = 8, start_ms = 100, stop_ms = 200}]
    unplug = [{node = "board", at_ms = 500, plug_ms = 700}]
    receiver_error_rate = {board = 1e-4}  # per node: probability that it alone samples a bit wrong
    receiver_flips = [{node = "board", bit = 20, at_ms = 0}]  # it samples bit 20 of its next frame wrong
    injected = [{at_ns = 1500000000, kind = "unplug", node = "gateway"}]   # any run-time kind, exact ns

``injected`` is how ``axebot replay`` gives the live faults of a run again, at the
virtual instant the bus took them, and the frames tools sent: an entry of kind
``tool_frame`` (``{at_ns, kind = "tool_frame", id, extended, data = "HEX"}``, not a fault
and not a run-time kind) is a frame the bus's ``tools`` node sends from ``at_ns``, as the
hub submitted it when a tool sent it.

Run-time kinds (``CanMedium.inject(kind, **params)``, ``axebot can fault KIND k=v``):
``bit_error_rate rate=R``, ``drop_acks rate=R``, ``babbling node=N id=I [dlc=D] [extended=B]``,
``stop_babbling node=N``, ``unplug node=N``, ``plug node=N``,
``receiver_error_rate node=N rate=R``, ``receiver_flip node=N bit=K``.
"""

from __future__ import annotations

from typing import Any

from network.can.frame import worst_case_bits
from network.errors import ConfigError
from network.scenario import check_keys, require_number

SCENARIO_KEYS = ("bit_error_rate", "drop_acks", "babbling", "unplug", "receiver_error_rate", "receiver_flips",
                 "injected")
BABBLING_KEYS = ("node", "id", "extended", "dlc", "data", "start_ms", "stop_ms")
UNPLUG_KEYS = ("node", "at_ms", "plug_ms")
FLIP_KEYS = ("node", "bit", "at_ms")
MAX_FRAME_BITS = worst_case_bits(8, extended=True)   # no classical frame is longer (IFS included)

# kind -> (required params, optional params)
INJECT_KINDS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "bit_error_rate": (("rate",), ()),
    "drop_acks": (("rate",), ()),
    "babbling": (("node", "id"), ("dlc", "extended", "data")),
    "stop_babbling": (("node",), ()),
    "unplug": (("node",), ()),
    "plug": (("node",), ()),
    "receiver_error_rate": (("node", "rate"), ()),
    "receiver_flip": (("node", "bit"), ()),
}


def ms_to_ns(value: Any, where: str) -> int:
    return int(round(require_number(value, where, minimum=0) * 1_000_000))


def _node(value: Any, where: str) -> str:
    if not isinstance(value, str) or not value:
        raise ConfigError(f"{where}: expected a node name, got {value!r}")
    return value


def _rate(value: Any, where: str) -> float:
    return float(require_number(value, where, minimum=0.0, maximum=1.0))


def validate_inject(kind: str, params: dict[str, Any]) -> dict[str, Any]:
    """Check a run-time fault; returns the normalised parameters."""
    if kind not in INJECT_KINDS:
        raise ConfigError(f"CAN fault {kind!r}: unknown kind; known kinds: {', '.join(sorted(INJECT_KINDS))}")
    required, optional = INJECT_KINDS[kind]
    check_keys(params, required + optional, f"fault {kind}")
    missing = [k for k in required if k not in params]
    if missing:
        raise ConfigError(f"CAN fault {kind}: missing {', '.join(missing)} (e.g. {kind} "
                          + " ".join(f"{k}=..." for k in required) + ")")
    where = f"fault {kind}"
    out: dict[str, Any] = {}
    if "rate" in params:
        out["rate"] = _rate(params["rate"], f"{where}.rate")
        if kind in ("bit_error_rate", "receiver_error_rate") and out["rate"] >= 1.0:
            raise ConfigError(f"{where}.rate: must be below 1 (every bit flipped is no bus)")
    if "node" in params:
        out["node"] = _node(params["node"], f"{where}.node")
    if "bit" in params:
        out["bit"] = _frame_bit(params["bit"], f"{where}.bit")
    if kind == "babbling":
        out.update(_babble_frame(params, where))
    return out


TOOL_FRAME = "tool_frame"
TOOL_FRAME_KEYS = ("id", "extended", "data")


def tool_frame(params: dict[str, Any], where: str) -> dict[str, Any]:
    """A replayed tool frame's ``id``, ``extended`` and ``data`` (hex), checked as a babbler's are."""
    check_keys(params, TOOL_FRAME_KEYS, where)
    if "id" not in params:
        raise ConfigError(f"{where}: a tool_frame needs its id")
    data = params.get("data", "")
    if not isinstance(data, str):
        raise ConfigError(f"{where}.data: expected hex bytes such as 'DEADBEEF', got {data!r}")
    return _babble_frame({**params, "dlc": len(data) // 2}, where)


def _frame_bit(value: Any, where: str) -> int:
    return int(require_number(value, where, minimum=0, maximum=MAX_FRAME_BITS - 1, integer=True))


def _babble_frame(params: dict[str, Any], where: str) -> dict[str, Any]:
    extended = params.get("extended", False)
    if not isinstance(extended, bool):
        raise ConfigError(f"{where}.extended: expected true or false, got {extended!r}")
    limit = 0x1FFFFFFF if extended else 0x7FF
    can_id = int(require_number(params["id"], f"{where}.id", minimum=0, maximum=limit, integer=True))
    dlc = int(require_number(params.get("dlc", 8), f"{where}.dlc", minimum=0, maximum=8, integer=True))
    data = params.get("data", bytes(dlc))
    if isinstance(data, str):
        try:
            data = bytes.fromhex(data)
        except ValueError:
            raise ConfigError(f"{where}.data: expected hex bytes such as 'DEADBEEF', got {data!r}") from None
    if isinstance(data, list):
        data = bytes(data)
    if not isinstance(data, (bytes, bytearray)) or len(data) != dlc:
        raise ConfigError(f"{where}.data: expected {dlc} bytes (hex string), got {data!r}")
    return {"id": can_id, "extended": extended, "dlc": dlc, "data": bytes(data)}


def schedule_from_scenario(faults: dict[str, Any] | None) -> tuple[dict[str, Any], list[tuple[int, str, dict]]]:
    """``[can.faults]`` → (initial rates, [(t_ns, kind, params), ...] in time order).

    The rates are ``bit_error_rate``, ``drop_acks`` and ``receiver_error_rate`` (node → rate).
    """
    faults = faults or {}
    if not isinstance(faults, dict):
        raise ConfigError("[can.faults] must be a table")
    check_keys(faults, SCENARIO_KEYS, "can.faults")
    rates: dict[str, Any] = {k: _rate(faults.get(k, 0.0), f"can.faults.{k}") for k in ("bit_error_rate", "drop_acks")}
    if rates["bit_error_rate"] >= 1.0:
        raise ConfigError("can.faults.bit_error_rate: must be below 1")
    per_node = faults.get("receiver_error_rate", {})
    if not isinstance(per_node, dict):
        raise ConfigError("can.faults.receiver_error_rate: expected a table of node = probability, e.g. {board = 1e-4}")
    rates["receiver_error_rate"] = {}
    for node, rate in per_node.items():
        where = f"can.faults.receiver_error_rate.{node}"
        rate = _rate(rate, where)
        if rate >= 1.0:
            raise ConfigError(f"{where}: must be below 1 (every bit sampled wrong is no receiver)")
        rates["receiver_error_rate"][_node(node, where)] = rate
    timeline: list[tuple[int, str, dict]] = []
    for i, entry in enumerate(_entries(faults.get("babbling", []), "babbling")):
        where = f"can.faults.babbling[{i}]"
        check_keys(entry, BABBLING_KEYS, where)
        params = {"node": _node(entry.get("node"), f"{where}.node")}
        if "id" not in entry:
            raise ConfigError(f"{where}: needs id = <CAN ID the node floods the bus with>")
        params.update(_babble_frame(entry, where))
        timeline.append((ms_to_ns(entry.get("start_ms", 0), f"{where}.start_ms"), "babbling", params))
        if "stop_ms" in entry:
            timeline.append((ms_to_ns(entry["stop_ms"], f"{where}.stop_ms"), "stop_babbling", {"node": params["node"]}))
    for i, entry in enumerate(_entries(faults.get("unplug", []), "unplug")):
        where = f"can.faults.unplug[{i}]"
        check_keys(entry, UNPLUG_KEYS, where)
        node = _node(entry.get("node"), f"{where}.node")
        timeline.append((ms_to_ns(entry.get("at_ms", 0), f"{where}.at_ms"), "unplug", {"node": node}))
        if "plug_ms" in entry:
            timeline.append((ms_to_ns(entry["plug_ms"], f"{where}.plug_ms"), "plug", {"node": node}))
    for i, entry in enumerate(_entries(faults.get("receiver_flips", []), "receiver_flips")):
        where = f"can.faults.receiver_flips[{i}]"
        check_keys(entry, FLIP_KEYS, where)
        if "bit" not in entry:
            raise ConfigError(f"{where}: needs bit = <frame bit, from SOF = 0, stuff bits counted>")
        params = {"node": _node(entry.get("node"), f"{where}.node"), "bit": _frame_bit(entry["bit"], f"{where}.bit")}
        timeline.append((ms_to_ns(entry.get("at_ms", 0), f"{where}.at_ms"), "receiver_flip", params))
    for i, entry in enumerate(_entries(faults.get("injected", []), "injected")):
        where = f"can.faults.injected[{i}]"
        params = {k: v for k, v in entry.items() if k not in ("at_ns", "kind")}
        at_ns = entry.get("at_ns")
        if isinstance(at_ns, bool) or not isinstance(at_ns, int) or at_ns < 0:
            raise ConfigError(f"{where}.at_ns: expected a non-negative integer of virtual ns")
        kind = entry.get("kind")
        if not isinstance(kind, str):
            raise ConfigError(f"{where}.kind: expected one of {', '.join(sorted(INJECT_KINDS))} or {TOOL_FRAME}")
        timeline.append((at_ns, kind, tool_frame(params, where) if kind == TOOL_FRAME else validate_inject(kind, params)))
    timeline.sort(key=lambda item: item[0])     # stable: ties keep file order
    return rates, timeline


def _entries(value: Any, name: str) -> list[dict[str, Any]]:
    if isinstance(value, dict):
        return [value]
    if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
        raise ConfigError(f"can.faults.{name}: expected a table or an array of tables")
    return value
