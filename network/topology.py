"""The network description: which nodes, of which types, on which buses, wired to what.

A network is data (Renode's platform files, SIL Kit's participant registry): a TOML file
the backplane reads, so a new board or a new robot is a new file and a node type, never
an edit here. The format (every key but ``name`` and the lists is optional)::

    name = "mybot"
    description = "one line shown by axebot networks"
    goal_node = "host"          # where `axebot goal` sends (default: the one node taking inputs)
    unread_sections = ["gw"]    # scenario tables no node here reads, accepted and ignored (the
                                # tables of a node type another network has in its place)

    [[node]]                    # one per node, in the conductor's order
    name = "world"              # a role name: lower-case letters, then letters, digits, _
    type = "mybot-world"        # an installed node type (network/node_types.py)
    shared = true               # one for the whole world (default: one per robot of a fleet)
    settings = {}               # the board's own set-up, given to it as scenario["node"]

    [[can]]                     # a CAN bus of each robot
    name = "can"                # its name; the scenario's [can] table configures it
    members = ["board", "host"] # per-robot nodes with a CAN controller on it
    bitrate = 500_000           # defaults for the scenario table's keys
    dbc = ["mybot.dbc"]         # its frame definitions, relative to this file

    [[ethernet]]                # an Ethernet link of each robot, members as for CAN
    name = "ethernet"
    members = ["host", "board"]
    latency_us = 200            # defaults for the scenario's [ethernet] table

    [[wire]]                    # pins of a per-robot node wired to the passive (shared) one
    node = "board"
    to = "world"
    pins = ["pwm"]              # the names of the pin signals it drives

Every error is one line naming the key (``ConfigError``). A run keeps its description
as ``network.json`` in the run directory, so every process of the run reads the same one.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any, Callable

from network import fleet, run_files
from network.errors import ConfigError
from network.participant import Participant
from network.scenario import check_keys, read_toml

NETWORK_FILE = run_files.NETWORK
TOP_KEYS = ("name", "description", "goal_node", "node", "can", "ethernet", "wire", "source_dir", "include",
            "unread_sections")
NODE_KEYS = ("name", "type", "shared", "settings")
BUS_KEYS = ("name", "members", "dbc")
WIRE_KEYS = ("node", "to", "pins")
ROLE_NAME = re.compile(r"[a-z][a-z0-9_]*[a-z_]\Z|[a-z]\Z")   # no trailing digit: board2 is robot 2's board
RESERVED = ("hub", "tools", "relay", "alive")                # names the run's own processes and keys use


@dataclass(frozen=True)
class NodeSpec:
    name: str
    type_name: str
    shared: bool
    settings: dict[str, Any] = field(default_factory=dict, hash=False, compare=False)
    base_dir: str | None = None           # where a module:Class type is looked for first

    @cached_property
    def cls(self) -> type[Participant]:
        """The node type's class, imported on first use."""
        from network import node_types
        return node_types.find(self.type_name, self.base_dir)


@dataclass(frozen=True)
class BusSpec:
    """A CAN bus or an Ethernet link of each robot; ``settings`` are its defaults for the
    scenario table of its name."""

    kind: str                      # "can" or "ethernet"
    name: str
    members: tuple[str, ...]
    settings: dict[str, Any] = field(default_factory=dict, hash=False)
    dbc: tuple[str, ...] = ()


@dataclass(frozen=True)
class WireSpec:
    node: str
    to: str
    pins: tuple[str, ...]


@dataclass(frozen=True)
class Topology:
    name: str
    description: str
    nodes: tuple[NodeSpec, ...]
    can: tuple[BusSpec, ...]
    ethernet: tuple[BusSpec, ...]
    wires: tuple[WireSpec, ...]
    goal_node: str | None
    source_dir: str | None = None        # where relative DBC paths are (the description's folder)
    raw: dict[str, Any] = field(default_factory=dict, hash=False, compare=False)

    # -------------------------------------------------------------- the nodes
    def node(self, name: str) -> NodeSpec:
        for spec in self.nodes:
            if spec.name == name:
                return spec
        raise KeyError(name)

    @property
    def shared_nodes(self) -> tuple[str, ...]:
        return tuple(n.name for n in self.nodes if n.shared)

    @property
    def robot_nodes(self) -> tuple[str, ...]:
        """The nodes every robot of a fleet has one of, in description order."""
        return tuple(n.name for n in self.nodes if not n.shared)

    @property
    def passive(self) -> str | None:
        """The passive participant (the world), if the network has one."""
        return next((n.name for n in self.nodes if n.shared and n.cls.passive), None)

    def roles(self, robots: int = 1) -> tuple[str, ...]:
        """Every participant of a run of ``robots`` robots, in the conductor's fixed order:
        the shared nodes, then robot 1's nodes, robot 2's, ..."""
        return (*self.shared_nodes, *(self.role(name, k) for k in range(1, robots + 1) for name in self.robot_nodes))

    role = staticmethod(fleet.role)

    def split(self, role: str) -> tuple[str, int]:
        """``(node name, robot)`` of a role; a shared node (and anything else) is robot 0."""
        if role in self.robot_nodes:
            return role, 1
        stem = role.rstrip("0123456789")
        if stem != role and stem in self.robot_nodes and not role[len(stem)] == "0":
            return stem, int(role[len(stem):])
        return role, 0

    def input_nodes(self) -> tuple[str, ...]:
        """The per-robot nodes whose type takes outside inputs."""
        return tuple(n.name for n in self.nodes if not n.shared and n.cls.takes_input())

    def input_roles(self, robots: int) -> tuple[str, ...]:
        """Every robot's roles that take outside inputs."""
        return tuple(self.role(name, k) for k in range(1, robots + 1) for name in self.input_nodes())

    def readers(self) -> tuple[str, ...]:
        """The per-robot nodes that stop before each read of the passive participant."""
        return tuple(w.node for w in self.wires if self.node(w.node).cls.reads_passive)

    def scenario_sections(self) -> tuple[str, ...]:
        """The scenario tables this network's buses and node types read."""
        out = [bus.name for bus in (*self.can, *self.ethernet)]
        for spec in self.nodes:
            out += [s for s in spec.cls.scenario_sections if s not in out]
        return tuple(out) + tuple(s for s in self.raw.get("unread_sections", []) if s not in out)

    def fleet_keys(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(k for n in self.nodes for k in n.cls.fleet_keys))

    def dbc_paths(self, bus: BusSpec) -> list[Path]:
        """The bus's DBC files (a description file's are made absolute when it is read)."""
        base = Path(self.source_dir) if self.source_dir else Path(".")
        return [(base / p).resolve() for p in bus.dbc]

    # ------------------------------------------------------------- the file
    def to_json(self) -> str:
        return json.dumps({**self.raw, "source_dir": self.source_dir}, indent=2, sort_keys=True) + "\n"

    def write(self, run_dir: Path) -> None:
        (Path(run_dir) / NETWORK_FILE).write_text(self.to_json())


def build(topology: Topology, role: str, scenario: dict[str, Any], run_dir: Path | None) -> Participant:
    """The participant of ``role``: a shared node sees the whole scenario and writes at the
    top of the run directory; robot K's sees its own view (``fleet.robot_scenario``) and
    writes into robot K's folder."""
    name, robot = topology.split(role)
    spec = topology.node(name)
    if spec.settings:
        scenario = {**scenario, "node": dict(spec.settings)}
    if spec.shared:
        node = spec.cls(scenario=scenario, run_dir=run_dir)
        node.role = name
        return node
    return fleet.build_node(spec.cls, name, scenario, run_dir, robot)


def build_all(topology: Topology, scenario: dict[str, Any], run_dir: Path | None) -> list[Participant]:
    """Every participant of the run, in the conductor's order. One that cannot be built
    closes the ones built before it (their buses and files) and its error goes on."""
    built: list[Participant] = []
    try:
        for role in topology.roles(fleet.robot_count(scenario)):
            built.append(build(topology, role, scenario, run_dir))
    except BaseException:
        for participant in built:
            participant.close()
        raise
    return built


def load_file(path: Path, find: Callable[[str], Path] | None = None) -> Topology:
    """A description from its TOML file, validated. ``include = "NAME"`` (a file relative to
    this one, or a name ``find`` turns into a file) puts another description first: its
    nodes, buses and wires, then this file's; a bus of a name the included file has gets
    this file's members and DBCs added to its own, and a node of such a name this file's
    settings over its own."""
    return parse(_load_raw(Path(path), find, ()), where=str(path))


def _load_raw(path: Path, find: Callable[[str], Path] | None, seen: tuple[Path, ...]) -> dict[str, Any]:
    path = path.resolve()
    raw = read_toml(path, "network description", seen)
    for bus in [b for kind in ("can", "ethernet") for b in raw.get(kind, []) if isinstance(b, dict)]:
        dbc = bus.get("dbc", [])
        if isinstance(dbc, list):           # each file's DBCs are relative to that file
            bus["dbc"] = [str((path.parent / d).resolve()) if isinstance(d, str) else d for d in dbc]
    raw["source_dir"] = str(path.parent)
    include = raw.pop("include", None)
    if include is None:
        return raw
    if not isinstance(include, str):
        raise ConfigError(f"{path}: include = {include!r}: name one network (a built-in's name or a file)")
    target = path.parent / include
    if not target.is_file():
        if find is None:
            raise ConfigError(f"{path}: include = {include!r}: no such file")
        target = find(include)
    return _merge(_load_raw(target, find, (*seen, path)), raw)


def _merge(base: dict[str, Any], layer: dict[str, Any]) -> dict[str, Any]:
    out = {**base, **{k: v for k, v in layer.items() if k not in ("node", "can", "ethernet", "wire")}}
    out["wire"] = [*_list(base, "wire"), *_list(layer, "wire")]
    nodes = [dict(n) for n in _list(base, "node")]
    for node in _list(layer, "node"):
        same = next((n for n in nodes if n.get("name") == node.get("name")), None)
        if same is None:
            nodes.append(node)
        elif set(node) <= {"name", "settings"} and isinstance(node.get("settings", {}), dict):
            same["settings"] = {**same.get("settings", {}), **node.get("settings", {})}
        else:
            raise ConfigError(f"node {node.get('name')!r} is in the included network already: a second entry "
                              "may give only its settings")
    out["node"] = nodes
    for kind in ("can", "ethernet"):
        buses = [dict(b) for b in _list(base, kind)]
        for bus in _list(layer, kind):
            same = next((b for b in buses if b.get("name") == bus.get("name")), None)
            if same is None:
                buses.append(bus)
                continue
            for key, value in bus.items():
                if key in ("members", "dbc") and isinstance(value, list) and isinstance(same.get(key, []), list):
                    same[key] = [*same.get(key, []), *value]
                else:
                    same[key] = value
        out[kind] = buses
    return out


def read(run_dir: Path) -> Topology:
    """The description a run was started with (``network.json`` in its directory)."""
    path = Path(run_dir) / NETWORK_FILE
    try:
        raw = json.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{path} missing: runs are made by 'axebot up' or 'axebot prepare'") from None
    except (OSError, ValueError) as err:
        raise ConfigError(f"{path}: not a network description ({err})") from None
    return parse(raw, where=str(path))


def parse(raw: Any, where: str = "network") -> Topology:
    """A description from its parsed form, validated: a ConfigError of one line names the key."""
    if not isinstance(raw, dict):
        raise ConfigError(f"{where}: a network description is a table")
    check_keys(raw, TOP_KEYS, "network")
    name = raw.get("name")
    if not isinstance(name, str) or not name:
        raise ConfigError(f"{where}: network.name: give the network a name")
    source = raw.get("source_dir") if isinstance(raw.get("source_dir"), str) else None
    nodes = tuple(_node(entry, i, source) for i, entry in enumerate(_list(raw, "node")))
    if not nodes:
        raise ConfigError(f"network {name}: no [[node]]: a network has at least one node")
    names = [n.name for n in nodes]
    for n in names:
        if names.count(n) > 1:
            raise ConfigError(f"network {name}: two nodes named {n!r}: node names are unique")
    robot_nodes = {n.name for n in nodes if not n.shared}
    buses = {kind: tuple(_bus(kind, entry, i, robot_nodes, name) for i, entry in enumerate(_list(raw, kind)))
             for kind in ("can", "ethernet")}
    bus_names = [b.name for kind in buses.values() for b in kind]
    for b in bus_names:
        if bus_names.count(b) > 1 or b in names:
            raise ConfigError(f"network {name}: the name {b!r} is used twice (bus and node names are unique)")
    for member in robot_nodes:
        on = [b.name for b in buses["can"] if member in b.members]
        if len(on) > 1:
            raise ConfigError(f"network {name}: node {member!r} is on the CAN buses {', '.join(on)}: a node has "
                              "one CAN controller here")
    wires = tuple(_wire(entry, i, nodes, name) for i, entry in enumerate(_list(raw, "wire")))
    pins = [(w.to, p) for w in wires for p in w.pins]
    for to, pin in pins:
        if pins.count((to, pin)) > 1:
            raise ConfigError(f"network {name}: pin {pin!r} is wired to {to!r} twice")
    goal = raw.get("goal_node")
    if goal is not None and goal not in robot_nodes:
        raise ConfigError(f"network {name}: goal_node = {goal!r}: not a per-robot node of this network")
    unread = raw.get("unread_sections", [])
    if not isinstance(unread, list) or not all(isinstance(s, str) and s for s in unread):
        raise ConfigError(f"network {name}: unread_sections = {unread!r}: a list of scenario table names")
    description = raw.get("description", "")
    if not isinstance(description, str):
        raise ConfigError(f"network {name}: description: expected a string")
    source = raw.get("source_dir")
    topology = Topology(name, description, nodes, buses["can"], buses["ethernet"], wires, goal,
                        source if isinstance(source, str) else None, raw={k: v for k, v in raw.items()
                                                                           if k != "source_dir"})
    return topology


def check_types(topology: Topology) -> None:
    """Load every node's type and check what the description asks of it: an unknown type,
    a second passive node, a wire to a node that is not passive."""
    for spec in topology.nodes:
        spec.cls
    passive = [n.name for n in topology.nodes if n.cls.passive]
    where = f"network {topology.name}"
    if len(passive) > 1:
        raise ConfigError(f"{where}: nodes {', '.join(passive)} are all passive: a network has one world")
    if passive and not topology.node(passive[0]).shared:
        raise ConfigError(f"{where}: node {passive[0]!r} is passive (a world): give it shared = true")
    for wire in topology.wires:
        if wire.to not in passive:
            raise ConfigError(f"{where}: wire from {wire.node!r} to {wire.to!r}: pins are wired to the passive "
                              "node (the world)")
    readers = topology.readers()
    if len(set(readers)) != len(readers) or len(readers) > 1:
        raise ConfigError(f"{where}: nodes {', '.join(readers)} all read the world before their inputs: one "
                          "node per robot may")
    if topology.goal_node is None and len(topology.input_nodes()) > 1:
        raise ConfigError(f"{where}: nodes {', '.join(topology.input_nodes())} take inputs: say which one "
                          "`axebot goal` sends to with goal_node")
    if topology.goal_node is not None and not topology.node(topology.goal_node).cls.takes_input():
        raise ConfigError(f"{where}: goal_node = {topology.goal_node!r}: its type takes no outside input")


def goal_node(topology: Topology) -> str | None:
    """Where `axebot goal` sends: ``goal_node``, else the one node taking inputs."""
    if topology.goal_node is not None:
        return topology.goal_node
    inputs = topology.input_nodes()
    return inputs[0] if inputs else None


def _list(raw: dict, key: str) -> list:
    value = raw.get(key, [])
    if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
        raise ConfigError(f"network.{key}: expected [[{key}]] tables")
    return value


def _node(entry: dict, i: int, base_dir: str | None) -> NodeSpec:
    where = f"node[{i}]"
    check_keys(entry, NODE_KEYS, where)
    name, type_name, shared = entry.get("name"), entry.get("type"), entry.get("shared", False)
    if not isinstance(name, str) or not ROLE_NAME.match(name) or name in RESERVED:
        raise ConfigError(f"{where}.name = {name!r}: a node name is lower-case letters, digits and _, starting "
                          f"with a letter and not ending in a digit, and none of {', '.join(RESERVED)}")
    if not isinstance(type_name, str) or not type_name:
        raise ConfigError(f"{where}.type: node {name!r} needs a type (axebot networks lists the installed ones)")
    if not isinstance(shared, bool):
        raise ConfigError(f"{where}.shared = {shared!r}: true (one for the whole world) or false (one per robot)")
    settings = entry.get("settings", {})
    if not isinstance(settings, dict):
        raise ConfigError(f"{where}.settings: a table of the node's own set-up")
    return NodeSpec(name, type_name, shared, settings, base_dir)


def _bus(kind: str, entry: dict, i: int, robot_nodes: set[str], network: str) -> BusSpec:
    where = f"{kind}[{i}]"
    name = entry.get("name")
    if not isinstance(name, str) or not ROLE_NAME.match(name):
        raise ConfigError(f"{where}.name = {name!r}: a bus name is lower-case letters, digits and _")
    members = entry.get("members")
    if not isinstance(members, list) or len(members) < 2 or not all(isinstance(m, str) for m in members):
        raise ConfigError(f"{where}.members: give the names of at least two nodes on {kind} bus {name!r}")
    for member in members:
        if member not in robot_nodes:
            raise ConfigError(f"network {network}: {kind} bus {name!r} member {member!r} is not a per-robot node "
                              f"of this network (nodes: {', '.join(sorted(robot_nodes)) or 'none'})")
        if members.count(member) > 1:
            raise ConfigError(f"{where}.members: {member!r} twice")
    dbc = entry.get("dbc", [])
    if isinstance(dbc, str):
        dbc = [dbc]
    if not isinstance(dbc, list) or not all(isinstance(d, str) for d in dbc) or (dbc and kind != "can"):
        raise ConfigError(f"{where}.dbc: a CAN bus's DBC files, as a list of paths")
    settings = {k: v for k, v in entry.items() if k not in BUS_KEYS}
    return BusSpec(kind, name, tuple(members), settings, tuple(dbc))


def _wire(entry: dict, i: int, nodes: tuple[NodeSpec, ...], network: str) -> WireSpec:
    where = f"wire[{i}]"
    check_keys(entry, WIRE_KEYS, where)
    by_name = {n.name: n for n in nodes}
    node, to, pins = entry.get("node"), entry.get("to"), entry.get("pins", [])
    if node not in by_name or by_name[node].shared:
        raise ConfigError(f"network {network}: {where}.node = {node!r}: not a per-robot node of this network")
    if to not in by_name or not by_name[to].shared:
        raise ConfigError(f"network {network}: {where}.to = {to!r}: not a shared node of this network")
    if not isinstance(pins, list) or not pins or not all(isinstance(p, str) and p for p in pins):
        raise ConfigError(f"{where}.pins: the names of the pin signals {node!r} drives")
    return WireSpec(node, to, tuple(pins))
