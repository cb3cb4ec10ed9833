"""Scenario files: the robot, its firmware, the network and the experiment as data.

A scenario is a TOML file among the built-in ones (``axebot/scenarios/``) or any path. It may list other
files in ``include = [...]`` (paths relative to itself, or names of the built-in
files such as ``"point.toml"``); included tables are merged
first, then the including file overrides them key by key: tables merge, and arrays (a
goal's ``[x, y, theta]``, a CAN fault list) are replaced whole. Two keys are different
(:func:`merge_layer`):

- ``[[mission]]`` steps add up: the steps of the included files, in include order, then
  the file's own (the node taking inputs runs them by ``at_s``), because a user who includes
  ``point.toml`` and writes one more step means one more step. A file that starts with
  ``replace_mission = true`` drops the included steps and keeps only its own.
- ``description`` describes one file: an included file's is not inherited (the plots
  of a run are titled with its scenario's name and description).

Each consumer validates its own section with :func:`check_keys`, so a misspelt key is
reported where it is read, with the known keys beside it.

Physical parameters are written ``name = {value = 0.025, unit = "m", source = "..."}``;
:func:`value_of` reads either that form or a bare number.
"""

from __future__ import annotations

import copy
import difflib
import tomllib
from importlib import metadata, resources
from pathlib import Path
from typing import Any, Iterable

from network.errors import ConfigError

SCENARIO_GROUP = "axebot.scenarios"


def _scenario_dirs() -> list[Path]:
    """The folders of built-in scenarios: each package registers one under the entry point
    group ``axebot.scenarios`` (its value a package whose folder holds the TOML files; this
    project's own is named ``axebot``). Package data, so an installed distribution finds
    them as a source checkout does; it is installed unzipped, so each is a real directory
    that includes resolve against."""
    entries = sorted(metadata.entry_points(group=SCENARIO_GROUP), key=lambda ep: (ep.name != "axebot", ep.name))
    return [Path(str(resources.files(ep.value))) for ep in entries]


SCENARIO_DIRS = _scenario_dirs()
SCENARIO_DIR = SCENARIO_DIRS[0] if SCENARIO_DIRS else Path(".")


def builtin_file(name: str) -> Path | None:
    """A built-in scenario file by its name in its folder (``point.toml``, ``base/network.toml``)."""
    return next((d / name for d in SCENARIO_DIRS if (d / name).exists()), None)


def builtin_names() -> list[str]:
    """The network scenarios shipped (not the task sets for ``axebot schedule``)."""
    return sorted({p.stem for d in SCENARIO_DIRS for p in d.glob("*.toml") if "[[task]]" not in p.read_text()})


def resolve(name_or_path: str | Path) -> Path:
    """A built-in scenario name (``point``) or a path to a TOML file."""
    path = Path(name_or_path)
    if path.suffix == ".toml" and path.exists():
        return path.resolve()
    builtin = builtin_file(f"{name_or_path}.toml")
    if builtin is not None:
        return builtin
    raise ConfigError(
        f"scenario {str(name_or_path)!r} not found: give a TOML file or one of "
        f"{', '.join(builtin_names())}"
    )


def load(name_or_path: str | Path) -> dict[str, Any]:
    """The merged scenario as plain dicts; ``scenario["name"]`` is its file stem."""
    path = resolve(name_or_path)
    data = _load_with_includes(path, seen=())
    data.setdefault("name", path.stem)
    return data


def loads(text: str, base_dir: Path = SCENARIO_DIR) -> dict[str, Any]:
    """Parse scenario text (used for the copy written into a run directory)."""
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"scenario text: {err}") from None
    return _merge_includes(raw, base_dir, seen=())


def read_toml(path: Path, what: str, seen: tuple[Path, ...] = ()) -> dict[str, Any]:
    """A TOML file of ``what`` (a scenario, a network description), or a ConfigError of one
    line: missing, not text, unreadable, not TOML, or an include cycle through ``seen``."""
    if path in seen:
        raise ConfigError(f"{path}: include cycle through {' -> '.join(map(str, seen))}")
    try:
        return tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{path}: file not found") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: not a text file; a {what} is TOML (UTF-8)") from None
    except OSError as err:
        raise ConfigError(f"{path}: cannot read ({err.strerror})") from None
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{path}: {err}") from None
    except RecursionError:
        raise ConfigError(f"{path}: nested too deeply to be a {what}") from None


def _load_with_includes(path: Path, seen: tuple[Path, ...]) -> dict[str, Any]:
    raw = read_toml(path, "scenario", seen)
    return _merge_includes(raw, path.parent, seen + (path,))


def _merge_includes(raw: dict[str, Any], base_dir: Path, seen: tuple[Path, ...]) -> dict[str, Any]:
    includes = raw.pop("include", [])
    if isinstance(includes, str):
        includes = [includes]
    if not isinstance(includes, list) or not all(isinstance(inc, str) for inc in includes):
        raise ConfigError(f"include = {includes!r}: give a file name or a list of file names, "
                          'e.g. include = ["base/network.toml"]')
    merged: dict[str, Any] = {}
    for inc in includes:
        path = (base_dir / inc).resolve()
        if not path.exists() and builtin_file(inc) is not None:
            path = builtin_file(inc).resolve()      # a user's file may include a built-in by name
        merged = merge_layer(merged, _load_with_includes(path, seen))
    merged.pop("description", None)
    return merge_layer(merged, raw)


def merge_layer(base: dict[str, Any], layer: dict[str, Any]) -> dict[str, Any]:
    """``layer`` over ``base`` as :func:`deep_merge`, except that ``[[mission]]`` steps add
    up unless ``layer`` says ``replace_mission = true``."""
    layer = dict(layer)
    replace = layer.pop("replace_mission", False)
    if not isinstance(replace, bool):
        raise ConfigError(f"replace_mission = {replace!r}: give true (drop the included [[mission]] steps) "
                          "or false (add this file's steps after them, the default)")
    out = deep_merge(base, layer)
    if replace and "mission" not in layer:
        out.pop("mission", None)
    elif not replace and isinstance(base.get("mission"), list) and isinstance(layer.get("mission"), list):
        out["mission"] = copy.deepcopy(base["mission"]) + copy.deepcopy(layer["mission"])
    return out


def deep_merge(base: dict[str, Any], override: dict[str, Any]) -> dict[str, Any]:
    """``override`` wins key by key; tables merge recursively, arrays replace (the
    ``[[mission]]`` rule is :func:`merge_layer`'s, for includes)."""
    out = copy.deepcopy(base)
    for key, val in override.items():
        if isinstance(val, dict) and isinstance(out.get(key), dict) and not _is_param(val):
            out[key] = deep_merge(out[key], val)
        else:
            out[key] = copy.deepcopy(val)
    return out


def _is_param(table: dict[str, Any]) -> bool:
    return "value" in table


def value_of(entry: Any, where: str = "") -> Any:
    """The value of ``{value=..., unit=..., source=...}`` or of a bare value."""
    if isinstance(entry, dict):
        if "value" not in entry:
            raise ConfigError(f"{where}: a parameter table needs a 'value' key")
        check_keys(entry, ("value", "unit", "source"), where)
        return entry["value"]
    return entry


def check_keys(table: dict[str, Any], allowed: Iterable[str], where: str) -> None:
    """Refuse keys a consumer does not know, naming the closest known one."""
    allowed = list(allowed)
    for key in table:
        if key not in allowed:
            close = difflib.get_close_matches(key, allowed, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            known = ", ".join(sorted(allowed))
            raise ConfigError(f"{where}.{key}: unknown key{hint}; known keys: {known}")


def section(scenario: dict[str, Any], name: str) -> dict[str, Any]:
    table = scenario.get(name, {})
    if not isinstance(table, dict):
        raise ConfigError(f"[{name}] must be a table")
    return table


def require_number(value: Any, where: str, *, minimum: float | None = None,
                   maximum: float | None = None, integer: bool = False) -> float | int:
    """A finite number in range, or a ConfigError naming the key."""
    ok_types = (int,) if integer else (int, float)
    if isinstance(value, bool) or not isinstance(value, ok_types):
        kind = "an integer" if integer else "a number"
        raise ConfigError(f"{where}: expected {kind}, got {value!r}")
    if value != value or value in (float("inf"), float("-inf")):
        raise ConfigError(f"{where}: must be finite, got {value!r}")
    if minimum is not None and value < minimum:
        raise ConfigError(f"{where}: {value!r} is below the minimum {minimum!r}")
    if maximum is not None and value > maximum:
        raise ConfigError(f"{where}: {value!r} is above the maximum {maximum!r}")
    return value
