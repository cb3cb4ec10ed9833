"""Run directories: where a run writes, and how a CLI finds the live one.

``axebot up`` creates ``runs/<run-id>/`` (or ``--run-dir``) and keeps ``run.json``
in it up to date::

    {"run_id": "...", "state": "starting" | "running" | "finished" | "failed" | "stopped",
     "launcher_pid": 1234 | null (a run prepared for compose.yaml), "router": "tcp/127.0.0.1:40123",
     "key_prefix": "axebot/<run-id>", "scenario": "point",
     "socketcand": {"host": "127.0.0.1", "port": 40124, "channel": "can0"},
     "uart_pty": "/dev/pts/7" | null}

A run is *live* while its state is "running" and its launcher process exists.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from network import run_files
from network.errors import UserError

DEFAULT_RUNS_ROOT = Path("runs")
RUN_FILE = run_files.RUN


@dataclass(frozen=True)
class RunInfo:
    run_dir: Path
    data: dict[str, Any]

    @property
    def run_id(self) -> str:
        return self.data["run_id"]

    @property
    def router(self) -> str:
        self._attachable()
        return self.data["router"]

    @property
    def key_prefix(self) -> str:
        self._attachable()
        return self.data["key_prefix"]

    def _attachable(self) -> None:
        if self.data.get("mode") == "inline":
            raise UserError(f"run {self.run_id} runs inline, in one process without Zenoh: nothing can attach "
                            "to it (start it without --inline to send goals or ask its status)")

    def is_live(self) -> bool:
        if self.data.get("state") != "running":
            return False
        pid = self.data.get("launcher_pid")
        # a prepared run (compose.yaml) has no launcher; its hub marks it finished
        return pid is None or _pid_exists(pid)


def new_run_id() -> str:
    """Sortable and unique enough for one machine: UTC time plus the pid."""
    return time.strftime("%Y%m%dT%H%M%S", time.gmtime()) + f"-{os.getpid()}"


REQUIRED_KEYS = ("run_id", "router", "key_prefix")


def read_run(run_dir: str | Path) -> RunInfo:
    path = Path(run_dir) / RUN_FILE
    data = read_json_object(path, "run description", missing=f"{run_dir}: not a run directory (no {RUN_FILE})")
    required = REQUIRED_KEYS[:1] if data.get("mode") == "inline" else REQUIRED_KEYS
    if not all(isinstance(data.get(k), str) for k in required):
        raise UserError(f"{path}: not a run description (needs {', '.join(REQUIRED_KEYS)})")
    return RunInfo(Path(run_dir), data)


def write_atomic(path: Path, text: str) -> None:
    """Replace ``path`` whole, so a reader never sees half a file."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)


def write_run(run_dir: Path, data: dict[str, Any]) -> None:
    write_atomic(run_dir / RUN_FILE, json.dumps(data, indent=2, sort_keys=True) + "\n")


def update_run(run_dir: Path, **changes: Any) -> dict[str, Any]:
    data = read_run(run_dir).data
    data.update(changes)
    write_run(run_dir, data)
    return data


def find_live_run(run_dir: str | Path | None = None, runs_root: Path = DEFAULT_RUNS_ROOT) -> RunInfo:
    """The run named by ``run_dir``, else the newest live run under ``runs_root``."""
    if run_dir is not None:
        info = read_run(run_dir)
        if not info.is_live():
            raise UserError(f"{run_dir}: run {info.run_id} is not running (state {info.data.get('state')!r})")
        return info
    candidates = sorted(runs_root.glob(f"*/{RUN_FILE}"), key=lambda p: p.stat().st_mtime, reverse=True)
    for path in candidates:
        try:
            info = read_run(path.parent)
        except UserError:
            continue
        if info.is_live():
            return info
    raise UserError(f"no live run under {runs_root}/: start one with 'axebot up' or pass --run-dir DIR")


def _pid_exists(pid: Any) -> bool:
    if not isinstance(pid, int) or pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def read_json_object(path: Path, what: str, missing: str | None = None) -> dict[str, Any]:
    """A run file that must hold one JSON object, or a UserError naming the file."""
    try:
        data = json.loads(path.read_text())
    except (FileNotFoundError, NotADirectoryError):
        raise UserError(missing or f"{path.parent}: not a finished run ({path.name} missing)") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise UserError(f"{path}: unreadable {what} ({err})") from None
    if not isinstance(data, dict):
        raise UserError(f"{path}: expected a JSON object ({what}), got {type(data).__name__}")
    return data
