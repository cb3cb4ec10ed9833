"""``axebot networks``: the networks that can be run and the node types installed."""

from __future__ import annotations

import argparse
import json

from axebot import networks
from network import node_types


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("networks", help="the built-in networks and the node types installed",
                              description="List the built-in networks (axebot up --network NAME) with their "
                                          "nodes and buses, and every node type registered under the entry "
                                          f"point group {node_types.ENTRY_POINT_GROUP!r}, with its package.")
    p.add_argument("--json", action="store_true", help="one JSON object")
    p.set_defaults(func=run)


def describe(name: str) -> dict:
    net = networks.resolve(name)
    return {"name": net.name, "description": net.description,
            "nodes": [{"name": n.name, "type": n.type_name, "shared": n.shared} for n in net.nodes],
            "can": [{"name": b.name, "members": list(b.members), **b.settings} for b in net.can],
            "ethernet": [{"name": b.name, "members": list(b.members)} for b in net.ethernet]}


def run(args: argparse.Namespace) -> int:
    found = {"networks": [describe(name) for name in networks.builtin_names()],
             "node_types": [{"name": t.name, "class": t.value, "package": t.package} for t in node_types.installed()]}
    if args.json:
        print(json.dumps(found, sort_keys=True))
        return 0
    print("networks (axebot up --network NAME, or a description file):")
    width = max([14, *(len(net["name"]) for net in found["networks"])])
    for net in found["networks"]:
        print(f"  {net['name']:<{width}} {net['description']}")
        nodes = ", ".join(f"{n['name']} ({n['type']}{', shared' if n['shared'] else ''})" for n in net["nodes"])
        print(f"  {'':<{width}} nodes: {nodes}")
        for kind in ("can", "ethernet"):
            for bus in net[kind]:
                rate = f" {bus['bitrate'] // 1000} kbit/s" if "bitrate" in bus else ""
                print(f"  {'':<{width}} {kind} {bus['name']}{rate}: {' - '.join(bus['members'])}")
    print(f"node types (entry point group {node_types.ENTRY_POINT_GROUP}):")
    for t in found["node_types"]:
        print(f"  {t['name']:<22} {t['class']:<40} from {t['package']}")
    return 0
