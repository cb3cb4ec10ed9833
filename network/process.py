"""What every emulator process shares: arguments, logging, signals, Zenoh set-up."""

from __future__ import annotations

import argparse
import json
import logging
import os
import signal
import sys
import threading
from pathlib import Path
from typing import Any

import zenoh

from network import access, runs, tls, zenoh_config
from network.errors import UserError
from network import run_files

# where a node on another host finds its router when no --router is given
ROUTER_ENV = "AXEBOT_ROUTER"


def base_arguments(role: str | None, description: str) -> argparse.ArgumentParser:
    """The options every process takes; ``role`` None: a node process, which is told its
    node (``--role NAME``, a node of the run's network) and robot (``--robot K``)."""
    parser = argparse.ArgumentParser(prog=f"axebot-{role or 'node'}", description=description)
    # --role makes each process's job visible in `ps` even though all are `python -m`
    if role is None:
        parser.add_argument("--role", required=True, metavar="NODE", help="the node of the run's network to run")
    else:
        parser.add_argument("--role", default=role, choices=[role])
    parser.add_argument("--run-dir", required=True, type=Path)
    parser.add_argument("--router", default=None,
                        help=f"the router's endpoint: tcp/127.0.0.1:<port> on the hub's host, tls/ADDR:PORT from "
                             f"another (default: ${ROUTER_ENV}, else the run.json router)")
    parser.add_argument("--key-prefix", default=None, help="axebot/<run-id> (default: from run.json)")
    if role is None:
        parser.add_argument("--robot", type=int, default=1, metavar="K",
                            help="which robot of a fleet this node belongs to (default 1)")
    return parser


def resolve_endpoints(args: argparse.Namespace, env: dict[str, str] | None = None) -> argparse.Namespace:
    """Fill ``--router`` and ``--key-prefix`` from the environment or run.json: a node on
    another host is told its router, never guesses one."""
    env = os.environ if env is None else env
    info = None
    if args.router is None or args.key_prefix is None:
        info = runs.read_run(args.run_dir).data
    if args.router is None:
        args.router = env.get(ROUTER_ENV) or info.get("router")
    if args.key_prefix is None:
        args.key_prefix = info.get("key_prefix")
    if not isinstance(args.router, str) or not isinstance(args.key_prefix, str):
        raise UserError(f"{args.run_dir}: no router or key prefix (give --router and --key-prefix)")
    zenoh_config.check_endpoint(args.router)
    return args


def client_config_for(run_dir: Path, router: str, name: str) -> zenoh.Config:
    """A client of ``router`` with ``name``'s credential of the run, and the run's
    certificate authority when the router is a tls/ endpoint."""
    ca = tls.ca_file(run_dir) if zenoh_config.is_tls(router) else None
    return zenoh_config.client_config(router, access.credential(run_dir, name), ca)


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


read_scenario = run_files.read_scenario


def open_session(role: str, run_dir: Path, config: zenoh.Config) -> zenoh.Session:
    """Open the session and record its effective loopback settings in the run."""
    out = run_dir / "zenoh" / f"{role}.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(zenoh_config.effective(config), indent=2, sort_keys=True) + "\n")
    return zenoh.open(config)
