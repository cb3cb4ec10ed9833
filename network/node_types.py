"""Node types found by name, the way python-can finds its interfaces (``can.interface``).

A network description names each node's type (``type = "battery-monitor"``). The name is
looked up in

1. the entry point group ``axebot.nodes``: an installed package declares its node types
   in its own ``pyproject.toml``, and needs nothing else::

       [project.entry-points."axebot.nodes"]
       battery-monitor = "battery_board.node:BatteryMonitor"

   This project registers its own types in exactly the same way;
2. or, written ``"package.module:Class"``, the class itself, importable from the folder of
   the network description that names it, or from ``sys.path`` (a node in a folder of
   one's own, before it is a package).

A node type is a :class:`network.participant.Participant` subclass; its class attributes
say what the backplane needs to know of it (see that class). Only the type asked for is
imported, so a command answers at once whatever else is installed.
"""

from __future__ import annotations

import importlib
import sys
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

from network.errors import ConfigError
from network.participant import Participant

ENTRY_POINT_GROUP = "axebot.nodes"


@dataclass(frozen=True)
class InstalledType:
    """One registered node type: its name, where its class is, and which package gives it."""

    name: str
    value: str
    package: str


def installed() -> list[InstalledType]:
    """Every node type registered under ``axebot.nodes``, by name."""
    found = {}
    for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
        package = ep.dist.name if ep.dist is not None else "?"
        found.setdefault(ep.name, InstalledType(ep.name, ep.value, package))
    return [found[name] for name in sorted(found)]


def find(type_name: str, base_dir: str | Path | None = None) -> type[Participant]:
    """The participant class of node type ``type_name``, or a ConfigError saying what is
    installed; a ``module:Class`` reference is looked for in ``base_dir`` first."""
    if not isinstance(type_name, str) or not type_name:
        raise ConfigError(f"node type {type_name!r}: give the name of an installed node type")
    if ":" in type_name:
        if base_dir is not None and str(base_dir) not in sys.path:
            sys.path.insert(0, str(base_dir))      # the user's own modules, beside their description
        return _load(type_name, type_name)
    for ep in metadata.entry_points(group=ENTRY_POINT_GROUP, name=type_name):
        return _load(ep.value, type_name)
    names = ", ".join(t.name for t in installed()) or "none"
    raise ConfigError(f"unknown node type {type_name!r}: installed node types are {names} "
                      f"(a package registers one under the entry point group {ENTRY_POINT_GROUP!r})")


def _load(reference: str, type_name: str) -> type[Participant]:
    module_name, _, attr = reference.partition(":")
    try:
        obj = importlib.import_module(module_name.strip())
        for part in attr.strip().split("."):
            obj = getattr(obj, part)
    except (ImportError, AttributeError) as err:
        raise ConfigError(f"node type {type_name!r}: cannot load {reference} ({err})") from None
    if not (isinstance(obj, type) and issubclass(obj, Participant)):
        raise ConfigError(f"node type {type_name!r}: {reference} is not a network.participant.Participant subclass")
    return obj
