"""What every emulator process shares: arguments, logging, signals, Zenoh set-up."""

from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
import threading
from pathlib import Path
from typing import Any

import zenoh

from network import zenoh_config


def base_arguments(role: str, description: str) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=f"axebot-{role}", description=description)
    # --role makes each process's job visible in `ps` even though all are `python -m`
    parser.add_argument("--role", default=role, choices=[role])
    parser.add_argument("--run-dir", required=True, type=Path)
    parser.add_argument("--router", required=True, help="the hub's endpoint, tcp/127.0.0.1:<port>")
    parser.add_argument("--key-prefix", required=True, help="axebot/<run-id>")
    return parser


def setup_logging(role: str) -> logging.Logger:
    # stdout/stderr are the per-process log file the launcher opened in the run directory
    logging.basicConfig(stream=sys.stderr, level=logging.INFO,
                        format=f"%(asctime)s {role} %(levelname)s %(name)s: %(message)s")
    logging.getLogger("can.interfaces.socketcand.socketcand").setLevel(logging.ERROR)
    return logging.getLogger(f"axebot.{role}")


def stop_event() -> threading.Event:
    """Set on SIGTERM or SIGINT, so the main loop can close Zenoh and flush files."""
    event = threading.Event()

    def _handler(signum: int, frame: Any) -> None:
        event.set()

    signal.signal(signal.SIGTERM, _handler)
    signal.signal(signal.SIGINT, _handler)
    return event


def read_scenario(run_dir: Path) -> dict[str, Any]:
    return json.loads((run_dir / "scenario.json").read_text())


def open_session(role: str, run_dir: Path, config: zenoh.Config) -> zenoh.Session:
    """Open the session and record its effective loopback settings in the run."""
    out = run_dir / "zenoh" / f"{role}.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(zenoh_config.effective(config), indent=2, sort_keys=True) + "\n")
    return zenoh.open(config)
