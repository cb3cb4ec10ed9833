"""``axebot up``: start the hub and every node of the network; stop them all cleanly.

Each role is its own ``python -m ...`` process in its own session (so a Ctrl-C in
the terminal reaches only the launcher, which then stops the others in order),
with stdout and stderr in ``<run-dir>/logs/<role>.log``. Readiness is the
liveliness token each process declares once it can take part. The nodes are the
network description's (``--network``, the scenario's ``network`` key, or AxeBot's).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import zenoh

from axebot import foxglove_live, hosts, networks
from network import access, fleet, keys, runs, scenario as scenarios, zenoh_config
from network import topology as topology_of
from network.topology import Topology
from network.errors import ConfigError, UserError
from network.liveliness import AliveRoles
from network.conductor import run_settings
from network.hub import parse_speed
from network.inputs_log import INPUTS_FILE, as_scenario_steps, read_inputs
from network import run_files

HUB_MODULE = "network.hub"
NODE_MODULE = "network.node_process"
READY_TIMEOUT_S = 60.0
STOP_GRACE_S = 2.5
ORDERLY_STOP_S = 2.0
LOG_TAIL_LINES = 15
CAN_WRITE_HELP = ("let CAN tools send frames on the bus, with the run's token (credentials/can_token, which the "
                  "'-i axebot' interface reads); without it the bus is read-only to tools (docs/can.md)")


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("up", help="start the whole network (the hub and every node)",
                              description="Start the processes of an emulated network: the hub and each node "
                                          "of its description (AxeBot's unless --network or the scenario names "
                                          "another).")
    p.add_argument("--scenario", default="idle",
                   help=f"built-in name ({', '.join(scenarios.builtin_names())}) or a TOML file")
    add_network_argument(p)
    p.add_argument("--speed", default="1", help="virtual seconds per wall second, or 'max' (default 1)")
    p.add_argument("--duration", type=float, default=None,
                   help="stop after this many virtual seconds and print a summary")
    p.add_argument("--run-dir", type=Path, default=None, help="default: runs/<run-id>")
    p.add_argument("--seed", type=int, default=None, help="override the scenario's [run] seed")
    p.add_argument("--robots", type=int, default=None, metavar="N",
                   help=f"a fleet of N robots (1..{fleet.MAX_ROBOTS}) in one arena, each with its own nodes, CAN "
                        "buses and Ethernet links (default: the scenario's [fleet] robots, else 1)")
    p.add_argument("--json", action="store_true", help="end with one JSON summary object on stdout")
    p.add_argument("--vcan", metavar="IFACE", default=None,
                   help="optional: mirror the bus onto a kernel SocketCAN interface (e.g. vcan0) in real-time runs")
    p.add_argument("--inline", action="store_true",
                   help="run the same network in this one process, without Zenoh: the same files, faster; "
                        "nothing can attach to it while it runs (no goal, status or CAN tools)")
    p.add_argument("--foxglove", metavar="PORT", type=int, nargs="?", const=foxglove_live.DEFAULT_PORT,
                   help=f"serve the run live to Foxglove or Lichtblick on ws://127.0.0.1:PORT "
                        f"(default {foxglove_live.DEFAULT_PORT}; 0 picks a free port)")
    p.add_argument("--view", nargs="?", const="", default=None, metavar="[HOST:]PORT",
                   help="serve a live web view of the run (arena, robot, rays, wheels, task timeline; click "
                        "and drag to send a goal) on 127.0.0.1 and a free port, or the port or address given")
    p.add_argument("--can-write", action="store_true", help=CAN_WRITE_HELP)
    hosts.add_arguments(p)
    p.set_defaults(func=run)
    register_prepare(subparsers)
    r = subparsers.add_parser("replay", help="run a finished run again, with its CLI inputs at their virtual times",
                              description="Re-run RUN: same scenario and seed, every input it logged "
                                          "(inputs.jsonl) applied at the same virtual instant, to the same end. "
                                          "The new run's files are byte-identical to the old one's.")
    r.add_argument("run", type=Path, metavar="RUN", help="the run directory to replay")
    r.add_argument("--speed", default="max", help="default: max")
    r.add_argument("--run-dir", type=Path, default=None, help="default: runs/<new run-id>")
    r.add_argument("--json", action="store_true")
    r.add_argument("--inline", action="store_true", help="replay in this one process (same files)")
    r.set_defaults(func=run_replay)


def add_network_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--network", default=None, metavar="NAME|FILE",
                        help=f"the network to emulate: a built-in ({', '.join(networks.builtin_names())}) or a "
                             f"description file (default: the scenario's network key, else {networks.DEFAULT}; "
                             "'axebot networks' lists them)")


def replay_scenario(run_dir: Path) -> tuple[dict[str, Any], float]:
    """The scenario of ``run_dir`` with its logged inputs as mission steps and bus faults,
    and its end time."""
    scenario = runs.read_json_object(run_dir / run_files.SCENARIO, "scenario")
    stats = runs.read_json_object(run_dir / run_files.HUB_STATS, "hub statistics")
    end_s = stats.get("t_virtual_s")
    if isinstance(end_s, bool) or not isinstance(end_s, (int, float)) or not end_s > 0:
        raise UserError(f"{run_dir / 'hub_stats.json'}: t_virtual_s must be a positive number of seconds")
    net = networks.of_run(run_dir)
    goal_node = topology_of.goal_node(net)
    check = None if goal_node is None else (lambda step: net.node(goal_node).cls.check_scenario({"mission": [step]}))
    mission, faults = as_scenario_steps(read_inputs(run_dir / INPUTS_FILE, check))
    if not isinstance(scenario.get("mission", []), list):
        raise UserError(f"{run_dir / 'scenario.json'}: mission must be a list of steps")
    scenario["mission"] = list(scenario.get("mission", [])) + mission
    buses = [bus.name for bus in net.can]
    for fault in faults:
        bus = fault.pop("bus", buses[0] if buses else None)
        if bus not in buses:
            raise UserError(f"{run_dir / INPUTS_FILE}: a fault on bus {bus!r}, which the run's network does not have")
        section = scenario.setdefault(bus, {})
        table = section.setdefault("faults", {}) if isinstance(section, dict) else None
        if not isinstance(table, dict):
            raise UserError(f"{run_dir / 'scenario.json'}: {bus}.faults must be a table")
        table["injected"] = list(table.get("injected", [])) + [fault]
    scenario["replay_of"] = str(run_dir)
    return scenario, float(end_s)


def run_replay(args: argparse.Namespace) -> int:
    speed = _speed(args.speed)
    scenario, duration = replay_scenario(args.run)
    topology = networks.of_run(args.run)
    check_scenario_at_the_edge(scenario, topology)
    run_id = runs.new_run_id()
    run_dir = prepare_run_dir(args.run_dir or runs.DEFAULT_RUNS_ROOT / run_id, scenario, topology)
    if args.inline:
        return run_inline_cli(run_dir, run_id, scenario, speed, duration, args.json, topology)
    return Processes(run_dir, run_id, scenario, speed, duration, topology=topology).run(json_summary=args.json)


def run(args: argparse.Namespace) -> int:
    speed = _speed(args.speed)
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise UserError(f"--duration {args.duration}: must be a positive number of virtual seconds")
    scenario, topology = load_checked_scenario(args.scenario, args.seed, args.robots, args.network)
    duration = args.duration if args.duration is not None else scenario.get("run", {}).get("duration_s")
    if duration is None and speed is None:
        raise UserError("--speed max needs --duration (or run.duration_s in the scenario)")
    if args.inline and args.vcan is not None:
        raise UserError("--vcan mirrors a live bus; an --inline run has none: leave one of them out")
    if args.inline and args.can_write:
        raise UserError("--can-write opens a live bus to CAN tools; an --inline run has none: leave one out")
    if args.inline and args.view is not None:
        raise UserError("--view watches a live run; an --inline run has nothing to attach to: leave one out")
    if args.view is not None:
        from axebot.web_view import parse_address
        parse_address(args.view)
    listen = hosts.checked(args)
    if args.inline and listen:
        raise UserError("--listen lets nodes on other hosts join; an --inline run has no router: leave one out")
    if args.inline and duration is None:
        raise UserError("--inline runs until --duration (or run.duration_s in the scenario): give one")
    if args.vcan is not None:
        from network.can.vcan_bridge import socketcan_available
        if not socketcan_available(args.vcan):
            raise UserError(f"--vcan {args.vcan}: this kernel has no SocketCAN interface {args.vcan} "
                            "(create it with 'ip link add dev vcan0 type vcan'); the CAN tools attach with "
                            "'-i axebot' without it")
    if args.foxglove is not None and not 0 <= args.foxglove <= 65535:
        raise UserError(f"--foxglove {args.foxglove}: a TCP port is 0..65535 (0 picks a free one)")
    run_id = runs.new_run_id()
    run_dir = prepare_run_dir(args.run_dir or runs.DEFAULT_RUNS_ROOT / run_id, scenario, topology)
    hosts.prepare_tls(run_dir, args)
    with foxglove_live.serving(run_dir, args.foxglove, json_output=args.json):
        if args.inline:
            return run_inline_cli(run_dir, run_id, scenario, speed, duration, args.json, topology)
        network = Processes(run_dir, run_id, scenario, speed, duration, vcan=args.vcan, listen=listen,
                            topology=topology)
        network.view = args.view
        network.can_write = args.can_write
        return network.run(json_summary=args.json)


def run_inline_cli(run_dir: Path, run_id: str, scenario: dict[str, Any], speed: float | None,
                   duration: float, json_summary: bool, topology: Topology) -> int:
    """``axebot up --inline``: the network in this process; Ctrl-C ends it at one instant."""
    from axebot.inline import InlineRun
    say = (lambda *a: print(*a, file=sys.stderr)) if json_summary else print
    runs.write_run(run_dir, {"run_id": run_id, "state": "running", "launcher_pid": os.getpid(), "mode": "inline",
                             "router": None, "key_prefix": None, "scenario": scenario.get("name"),
                             "speed": speed or "max", "duration_s": duration, "socketcand": None, "uart_pty": None,
                             "robots": fleet.robot_count(scenario), "network": topology.name})
    say(f"axebot: inline run {run_id} ({_named(scenario, topology)}, speed {'max' if speed is None else speed}, "
        f"{duration:g} s virtual) in {run_dir}")
    stop = threading.Event()
    previous = {sig: signal.signal(sig, lambda *_: stop.set()) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        stats = InlineRun(scenario, run_dir, duration, speed, warn=lambda msg: print(f"axebot: {msg}", file=sys.stderr),
                          topology=topology).run(should_stop=stop.is_set)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    runs.update_run(run_dir, state="finished" if stats["ended_by"] == "duration" else "stopped")
    from axebot.report import summarise
    summary = summarise(run_dir, on_plot=say)
    print(json.dumps(summary, sort_keys=True)) if json_summary else say(summary["text"])
    say(f"  real-time factor {stats['real_time_factor']:g} ({stats['rounds_per_virtual_s']:g} rounds per virtual s)")
    return 0


def _named(scenario: dict[str, Any], topology: Topology) -> str:
    """How a run is announced: its scenario, and its network when that is not the default."""
    name = str(scenario.get("name"))
    return name if topology.name == networks.DEFAULT else f"{name} on network {topology.name}"


def load_checked_scenario(name: str, seed: int | None, robots: int | None = None,
                          network: str | None = None) -> tuple[dict[str, Any], Topology]:
    """The merged scenario and the network it runs on, refused here with one clear line if
    any node would refuse them."""
    scenario = scenarios.load(name)
    topology = networks.of_scenario(scenario, network)
    if seed is not None:
        scenario.setdefault("run", {})["seed"] = seed
    if robots is not None:
        if not 1 <= robots <= fleet.MAX_ROBOTS:
            raise UserError(f"--robots {robots}: a fleet has 1..{fleet.MAX_ROBOTS} robots")
        scenario = fleet.with_robots(scenario, robots)
    check_scenario_at_the_edge(scenario, topology)
    return scenario, topology


def check_scenario_at_the_edge(scenario: dict[str, Any], topology: Topology | None = None) -> None:
    """Every model built once (``check_scenario``), its refusal as one ConfigError line.

    Each node type's own cheap checks (``Participant.check_scenario``) come first: a
    failure after other nodes opened their CAN buses would add python-can's shutdown
    warnings to the line.
    The models' own ValueErrors (a seed < 0, a CAN tx_order) are worded for a user.
    """
    from axebot.inline import check_scenario

    name = scenario.get("name", "scenario")
    try:
        topology = topology or networks.of_scenario(scenario)
        for spec in topology.nodes:
            spec.cls.check_scenario(scenario)
        check_scenario(scenario, topology)
    except UserError:
        raise
    except ValueError as err:
        raise ConfigError(f"{name}: {err}") from None
    except OverflowError as err:
        raise ConfigError(f"{name}: a number is too large for the models ({err}); "
                          "check the values you changed") from None


def prepare_run_dir(run_dir: Path, scenario: dict[str, Any], topology: Topology, relay: bool = False) -> Path:
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
        (run_dir / "logs").mkdir(exist_ok=True)
    except OSError as err:
        raise UserError(f"--run-dir {run_dir}: cannot make the run directory there ({err.strerror}); "
                        "name a folder you may write in") from None
    (run_dir / run_files.SCENARIO).write_text(json.dumps(scenario, indent=2, sort_keys=True) + "\n")
    topology.write(run_dir)
    access.create(run_dir, relay=relay)
    return run_dir


def register_prepare(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("prepare", help="write a run directory for processes started by hand "
                                              "or by compose.yaml", description=(
        "Create a run directory (scenario.json, run.json) without starting anything; each process "
        "is then started with its own command line, as compose.yaml does."))
    p.add_argument("--scenario", default="idle")
    add_network_argument(p)
    p.add_argument("--run-dir", type=Path, required=True)
    p.add_argument("--run-id", required=True)
    p.add_argument("--router", required=True, help="tcp/127.0.0.1:<port> the hub will listen on")
    p.add_argument("--socketcand-port", type=int, required=True)
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--robots", type=int, default=None, metavar="N", help="a fleet of N robots")
    p.add_argument("--can-write", action="store_true", help=CAN_WRITE_HELP + "; the hub reads it from run.json")
    hosts.add_arguments(p, relay=True)
    p.set_defaults(func=run_prepare)


def run_prepare(args: argparse.Namespace) -> int:
    if not zenoh_config.check_endpoint(args.router).startswith("tcp/127.0.0.1:"):
        raise UserError(f"--router {args.router}: the hub's own endpoint is tcp/127.0.0.1:<port>; "
                        "name the ones for other hosts with --listen tls/ADDR:PORT")
    listen = hosts.checked(args)
    scenario, topology = load_checked_scenario(args.scenario, args.seed, args.robots, args.network)
    run_dir = prepare_run_dir(args.run_dir, scenario, topology, relay=bool(args.relay_listen))
    hosts.prepare_tls(run_dir, args)
    # no launcher watches a prepared run: it is live while its state says so
    runs.write_run(run_dir, {"run_id": args.run_id, "state": "running", "launcher_pid": None,
                             "router": args.router, "listen": listen, "key_prefix": keys.prefix(args.run_id),
                             "scenario": scenario.get("name"), "speed": None, "duration_s": None,
                             "socketcand": {"host": "127.0.0.1", "port": args.socketcand_port, "channel": "can0"},
                             "uart_pty": None, "robots": fleet.robot_count(scenario), "network": topology.name,
                             "can_write": args.can_write})
    print(f"prepared {run_dir} for run {args.run_id}")
    return 0


def _speed(text: str) -> float | None:
    try:
        return parse_speed(text)
    except ValueError:
        raise UserError(f"--speed {text!r}: give a positive number or 'max'") from None


def end_by_pid(procs: Any, grace_s: float) -> None:
    """SIGTERM to each process still running, SIGKILL to any still there ``grace_s`` later."""
    procs = list(procs)
    for proc in procs:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
    deadline = time.monotonic() + grace_s
    for proc in procs:
        try:
            proc.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def free_loopback_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


class Processes:
    """The processes of a distributed run (the hub and every node), started, supervised
    and stopped by pid."""

    def __init__(self, run_dir: Path, run_id: str, scenario: dict[str, Any],
                 speed: float | None, duration: float | None, vcan: str | None = None,
                 hold: bool = False, listen: list[str] | None = None, topology: Topology | None = None) -> None:
        self.topology = topology or networks.of_scenario(scenario)
        self.run_dir = run_dir
        self.listen = list(listen or [])
        self.vcan = vcan
        self.hold = hold
        self.run_id = run_id
        self.scenario = scenario
        self.speed = speed
        self.duration = duration
        self.prefix = keys.prefix(run_id)
        self.router = f"tcp/127.0.0.1:{free_loopback_port()}"
        self.socketcand = {"host": "127.0.0.1", "port": free_loopback_port(), "channel": "can0"}
        self.procs: dict[str, subprocess.Popen] = {}
        self.nodes = self.topology.roles(fleet.robot_count(scenario))   # the hub's participants
        self.lost: set[str] = set()           # nodes that died while the run went on
        self._signal: int | None = None
        self._wake = threading.Event()
        self.view: str | None = None          # --view: the web view's [HOST:]PORT ("" for a free port)
        self._summary_due: tuple[Any, bool] | None = None   # a run that ended whole: summarised at the very end
        self.can_write = False                # --can-write: tools with the run's token may send frames

    # --- processes -------------------------------------------------------------
    def _command(self, role: str) -> list[str]:
        name, robot = self.topology.split(role)
        cmd = [sys.executable, "-m", HUB_MODULE if role == "hub" else NODE_MODULE, "--role", name,
               "--run-dir", str(self.run_dir), "--router", self.router, "--key-prefix", self.prefix]
        if robot > 1:
            cmd += ["--robot", str(robot)]
        if role == "hub":
            cmd += ["--attach-timeout", repr(self.ready_timeout_s()),
                    "--speed", "max" if self.speed is None else repr(self.speed),
                    "--socketcand-port", str(self.socketcand["port"])]
            if self.duration is not None:
                cmd += ["--duration", repr(float(self.duration))]
            if self.vcan is not None:
                cmd += ["--vcan", self.vcan]
            if self.hold:
                cmd += ["--hold"]
            if self.can_write:
                cmd += ["--can-write"]
            for endpoint in self.listen:
                cmd += ["--listen", endpoint]
        return cmd

    def ready_timeout_s(self) -> float:
        """How long the nodes may take to start: a fleet's 3N + 1 processes start at once and
        share the machine's cores, so the time grows with them (one robot: READY_TIMEOUT_S)."""
        return READY_TIMEOUT_S * max(1.0, len(self.nodes) / len(self.topology.roles(1)))

    def _spawn(self, role: str) -> None:
        log = open(self.run_dir / "logs" / f"{role}.log", "ab")
        self.procs[role] = subprocess.Popen(self._command(role), stdout=log, stderr=subprocess.STDOUT,
                                            stdin=subprocess.DEVNULL, start_new_session=True)
        log.close()

    def _dead(self) -> list[str]:
        return [role for role, proc in self.procs.items() if proc.poll() is not None]

    def stop_all(self) -> None:
        """Stop every process we started, by pid, within STOP_GRACE_S + ORDERLY_STOP_S.

        First the hub alone: it ends the run at a window boundary and tells each node to
        close its files, so every file of the run ends at the same virtual instant. Then
        SIGTERM to whatever is left, then SIGKILL.
        """
        hub = self.procs.get("hub")
        if hub is not None and hub.poll() is None:
            hub.send_signal(signal.SIGTERM)
            deadline = time.monotonic() + ORDERLY_STOP_S
            while time.monotonic() < deadline and any(p.poll() is None for p in self.procs.values()):
                time.sleep(0.02)
        end_by_pid(self.procs.values(), STOP_GRACE_S)

    def log_tail(self, role: str) -> str:
        path = self.run_dir / "logs" / f"{role}.log"
        try:
            lines = path.read_text(errors="replace").splitlines()
        except FileNotFoundError:
            return "(no log)"
        return "\n".join("    " + line for line in lines[-LOG_TAIL_LINES:])

    # --- lifecycle -------------------------------------------------------------
    def run(self, json_summary: bool = False) -> int:
        previous = {sig: signal.signal(sig, self._on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
        try:
            code = self._run(json_summary)
        finally:
            self.stop_all()
            for sig, handler in previous.items():
                signal.signal(sig, handler)
        # the recording, the summary and its plots once every process has ended and the live
        # views have closed their ports: a long plot holds nothing open
        if self._summary_due is not None:
            self._summary(*self._summary_due)
        return code

    def _on_signal(self, signum: int, frame: Any) -> None:
        self._signal = signum
        self._wake.set()

    def start(self, say: Any) -> "_Watcher | int":
        """Every process started and ready: the liveliness watcher, or the exit code of why not."""
        runs.write_run(self.run_dir, {"run_id": self.run_id, "state": "starting", "launcher_pid": os.getpid(),
                                      "router": self.router, "listen": self.listen, "key_prefix": self.prefix,
                                      "scenario": self.scenario.get("name"), "speed": self.speed or "max",
                                      "duration_s": self.duration, "socketcand": self.socketcand, "uart_pty": None,
                                      "robots": fleet.robot_count(self.scenario), "network": self.topology.name})
        self._spawn("hub")
        if not self._wait_listening():
            if self._signal is not None:
                return self._stopped(say)
            return self._fail("hub", "did not open its Zenoh router", say)
        try:
            watcher = _Watcher(self.router, self.prefix, access.credential(self.run_dir, access.TOOLS))
        except zenoh.ZError as err:
            return self._fail("hub", f"cannot be reached at {self.router} ({err})", say)
        for role in self.nodes:
            self._spawn(role)
        failed = self._wait_ready(watcher)
        if self._signal is not None or failed:
            watcher.__exit__()
            return self._stopped(say) if self._signal is not None else self._fail(failed, "did not become ready", say)
        pty_file = self.run_dir / "uart_pty"
        runs.update_run(self.run_dir, state="running", pids={role: proc.pid for role, proc in self.procs.items()},
                        uart_pty=pty_file.read_text().strip() if pty_file.exists() else None)
        return watcher

    def _run(self, json_summary: bool) -> int:
        say = (lambda *a: print(*a, file=sys.stderr)) if json_summary else print
        watcher = self.start(say)
        if isinstance(watcher, int):
            return watcher
        with watcher:
            info = runs.read_run(self.run_dir).data
            say(f"axebot: run {self.run_id} up ({_named(self.scenario, self.topology)}, "
                f"speed {'max' if self.speed is None else self.speed}"
                f"{'' if self.duration is None else f', {self.duration:g} s virtual'})")
            say(f"  run directory  {self.run_dir}")
            robots = fleet.robot_count(self.scenario)
            if robots > 1:
                names = self.topology.robot_nodes
                say(f"  fleet          {robots} robots: robot K's nodes are {', '.join(n + 'K' for n in names)} "
                    f"(robot 1: {', '.join(names)}), its files in robotK/; axebot goal/status --robot K")
            say(f"  logs           {self.run_dir / 'logs'}/<role>.log")
            if info.get("socketcand"):
                sc = info["socketcand"]
                say(f"  CAN tools      python -m can.viewer -i axebot   (socketcand {sc['host']}:{sc['port']}, "
                    f"{'writable with credentials/can_token' if self.can_write else 'read-only'})")
            for endpoint in self.listen:
                say(f"  other hosts    --router {endpoint}   (with a copy of the run directory: docs/deploy.md)")
            if info.get("uart_pty"):
                say(f"  PSoC UART      python -m serial.tools.miniterm {info['uart_pty']} 115200")
            if self.duration is None:
                say("  stop with Ctrl-C")
            watcher.on_gone = lambda role: self._wake.set()     # a token gone wakes the supervisor at once
            from axebot.watch import watching
            with watching(self.run_dir, self.scenario, self.duration, self.view, say, json_summary):
                return self._supervise(watcher, say, json_summary)

    def _wait_listening(self) -> bool:
        """Until the hub's router accepts TCP on its loopback port (or the hub died)."""
        port = int(self.router.rsplit(":", 1)[1])
        deadline = time.monotonic() + READY_TIMEOUT_S
        while time.monotonic() < deadline and self.procs["hub"].poll() is None and self._signal is None:
            try:
                with socket.create_connection(("127.0.0.1", port), timeout=0.2):
                    return True
            except OSError:
                time.sleep(0.05)
        return False

    def _wait_ready(self, watcher: "_Watcher") -> str | None:
        missing = watcher.wait_for(("hub", *self.nodes), self.ready_timeout_s(),
                                   lambda: bool(self._dead()) or self._signal is not None)
        dead = self._dead()
        if dead:
            return dead[0]
        if self._signal is not None:
            return None
        return missing[0] if missing else None

    def _supervise(self, watcher: "_Watcher", say: Any, json_summary: bool) -> int:
        """A node that exits is a hardware fault the hub handles (the run goes on without
        it), unless the scenario says ``[run] on_node_loss = "stop"``; the run has ended
        normally when the hub has recorded its end (hub_stats.json) and exits 0."""
        stop_on_loss = run_settings(self.scenario)["on_node_loss"] == "stop"
        while True:
            if self._signal is not None:
                return self._stopped(say, json_summary)
            hub = self.procs["hub"]
            if hub.poll() is not None:
                if hub.returncode == 0:
                    return self._finish(say, json_summary)
                return self._fail("hub", f"exited with code {hub.returncode}", say)
            ended = (self.run_dir / run_files.HUB_STATS).exists()
            for role in self._dead():
                if role == "hub" or role in self.lost or ended:
                    continue
                code = self.procs[role].returncode
                if stop_on_loss or role == self.topology.passive:
                    return self._fail(role, f"exited with code {code}" if code else "left the run before it ended",
                                      say)
                self.lost.add(role)
                say(f"axebot: {role} died (exit code {code}); the run goes on without it, as a hardware "
                    "fault of that node (the hub names it in failure.json)")
            self._wake.wait(0.1)
            self._wake.clear()          # a signal is kept in self._signal, seen at the top

    def _stopped(self, say: Any, json_summary: bool = False) -> int:
        self.stop_all()
        runs.update_run(self.run_dir, state="stopped")
        say(f"axebot: stopped by {signal.Signals(self._signal).name}; all processes ended")
        # the hub recorded the end only if it ended the run at one instant and told every
        # node to close its files: then what ran is a whole run, worth its summary and plots
        if (self.run_dir / run_files.HUB_STATS).exists():
            self._summary_due = (say, json_summary)
        return 128 + self._signal

    def _finish(self, say: Any, json_summary: bool) -> int:
        deadline = time.monotonic() + STOP_GRACE_S + 2
        while time.monotonic() < deadline and len(self._dead()) < len(self.procs):
            time.sleep(0.05)
        failed = [r for r in self._dead() if self.procs[r].returncode != 0 and r not in self.lost]
        if failed:
            return self._fail(failed[0], f"exited with code {self.procs[failed[0]].returncode}", say)
        runs.update_run(self.run_dir, state="finished")
        if self.lost:
            lost = (run_files.read_json(self.run_dir, run_files.FAILURE) or {}).get("lost", [])
            said = ", ".join(f"{n['role']} at t={n['t_virtual_s']:.3f} s" for n in lost) or ", ".join(sorted(self.lost))
            say(f"axebot: the run went on without {said} (lost nodes, see failure.json)")
        self._summary_due = (say, json_summary)
        return 0

    def _summary(self, say: Any, json_summary: bool) -> None:
        from axebot.mcap_record import write_mcap
        from axebot.report import summarise
        write_mcap(self.run_dir)
        summary = summarise(self.run_dir, on_plot=say)
        if json_summary:
            print(json.dumps(summary, sort_keys=True))
        else:
            say(summary["text"])

    def _fail(self, role: str, why: str, say: Any) -> int:
        failure = self.run_dir / run_files.FAILURE
        if failure.exists() and role == "hub":
            try:
                detail = json.loads(failure.read_text())
                role, why = detail["role"], detail["reason"]
            except (ValueError, KeyError, TypeError):
                pass                                # the hub's own exit code and log say enough
        elif role == "hub":
            # a hub that died without a word (kill -9): said where a user and the tools look
            from network.hub import write_failure
            write_failure(self.run_dir, role, why, None, run_goes_on=False)
        self.stop_all()
        runs.update_run(self.run_dir, state="failed")
        print(f"axebot: {role} {why}; stopped the others. Last lines of {role}.log:", file=sys.stderr)
        if role in self.procs:
            print(self.log_tail(role), file=sys.stderr)
        return 1


class _Watcher(AliveRoles):
    """The launcher's own Zenoh client, watching the run's liveliness tokens."""

    def __init__(self, router: str, prefix: str, credential: tuple[str, str]) -> None:
        # a client session retries for connect/timeout_ms if the hub is not listening yet
        self.session = zenoh.open(zenoh_config.client_config(router, credential))
        super().__init__(self.session, prefix)

    def __enter__(self) -> "_Watcher":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.session.close()
