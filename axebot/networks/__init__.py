"""The networks shipped with the emulator, found by name, and a user's by path.

``resolve("axebot")`` is a built-in description (a TOML file beside this module);
``resolve("my/net.toml")`` a user's. The network a scenario runs on is its top-level
``network`` key, else :data:`DEFAULT`; ``axebot up --network`` overrides both.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Any

from network import topology
from network.errors import ConfigError

NETWORK_DIR = Path(str(resources.files("axebot.networks")))
DEFAULT = "axebot"


def builtin_names() -> list[str]:
    return sorted(p.stem for p in NETWORK_DIR.glob("*.toml"))


def resolve(name_or_path: str | Path) -> topology.Topology:
    """A built-in network by name, or a description file, loaded and validated."""
    return topology.load_file(find(name_or_path), find)


def find(name_or_path: str | Path) -> Path:
    """The description file of a built-in network's name, or the file named."""
    path = Path(name_or_path)
    if path.suffix == ".toml" and path.exists():
        return path
    builtin = NETWORK_DIR / f"{name_or_path}.toml"
    if builtin.exists():
        return builtin
    raise ConfigError(f"network {str(name_or_path)!r} not found: give a description file (.toml) or one of "
                      f"{', '.join(builtin_names())}")


def of_scenario(scenario: dict[str, Any], override: str | Path | None = None) -> topology.Topology:
    """The network ``scenario`` runs on: ``override``, else its ``network`` key, else the default."""
    name = override if override is not None else scenario.get("network", DEFAULT)
    if not isinstance(name, (str, Path)):
        raise ConfigError(f"network = {name!r}: give a built-in network's name or a description file")
    return resolve(name)


def of_run(run_dir: str | Path) -> topology.Topology:
    """The network a run ran on: its ``network.json`` (a run from before network
    descriptions, which has none, ran on AxeBot's)."""
    if (Path(run_dir) / topology.NETWORK_FILE).exists():
        return topology.read(Path(run_dir))
    return resolve(DEFAULT)
