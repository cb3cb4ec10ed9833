"""``axebot up``, ``axebot replay`` and ``axebot prepare``: the command lines that start a
run, in processes (``axebot.supervisor``) or inline, after ``axebot.run_setup`` has checked
its scenario and written its run directory. The nodes are the network description's
(``--network``, the scenario's ``network`` key, or AxeBot's).
"""

from __future__ import annotations

import argparse
import gc
import math
import os
import signal
import sys
import threading
from pathlib import Path
from typing import Any

from axebot import foxglove_live, hosts, networks
from axebot.run_setup import (announced_name, check_scenario_at_the_edge, load_checked_scenario,
                              prepare_run_dir, removed_if_never_started, replay_scenario)
from axebot.supervisor import Processes
from network import fleet, keys, runs, scenario as scenarios, zenoh_config
from network.topology import Topology
from network.errors import UserError
from network.hub import parse_speed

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
    p.add_argument("--ros2", action="store_true",
                   help="run the ROS 2 bridge with it ('axebot ros2': /clock, odom, sensors, goal_pose; loopback "
                        "DDS; pip install 'axebot-emulator[ros2]', docs/ros2.md)")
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


def run_replay(args: argparse.Namespace) -> int:
    speed = _speed(args.speed)
    scenario, duration = replay_scenario(args.run)
    topology = networks.of_run(args.run)
    check_scenario_at_the_edge(scenario, topology)
    run_id = runs.new_run_id()
    run_dir = args.run_dir or runs.DEFAULT_RUNS_ROOT / run_id
    with removed_if_never_started(run_dir):
        prepare_run_dir(run_dir, scenario, topology)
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
    if args.inline and args.ros2:
        raise UserError("--ros2 attaches to a live run; an --inline run has nothing to attach to: leave one out")
    if args.ros2:
        from axebot.ros2_dds import missing
        why = missing()
        if why is not None:
            raise UserError(f"--ros2: {why}")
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
    run_dir = args.run_dir or runs.DEFAULT_RUNS_ROOT / run_id
    with removed_if_never_started(run_dir):
        return _start(args, run_id, prepare_run_dir(run_dir, scenario, topology), scenario, topology, speed,
                      duration, listen)


def _start(args: argparse.Namespace, run_id: str, run_dir: Path, scenario: dict[str, Any], topology: Topology,
           speed: float | None, duration: float | None, listen: Any) -> int:
    hosts.prepare_tls(run_dir, args)
    with foxglove_live.serving(run_dir, args.foxglove, json_output=args.json):
        if args.inline:
            return run_inline_cli(run_dir, run_id, scenario, speed, duration, args.json, topology)
        network = Processes(run_dir, run_id, scenario, speed, duration, vcan=args.vcan, listen=listen,
                            topology=topology)
        network.view = args.view
        network.can_write = args.can_write
        network.ros2 = args.ros2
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
    say(f"axebot: inline run {run_id} ({announced_name(scenario, topology)}, speed {'max' if speed is None else speed}, "
        f"{duration:.3f} s virtual) in {run_dir}")
    from axebot.recording_job import RecordingJob
    # forked now, before the run opens its files: the recorder's libraries load on the other
    # core while the run goes on in this one's thread
    recording = RecordingJob(run_dir)
    stop = threading.Event()
    previous = {sig: signal.signal(sig, lambda *_: stop.set()) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        stats = InlineRun(scenario, run_dir, duration, speed, warn=lambda msg: print(f"axebot: {msg}", file=sys.stderr),
                          topology=topology).run(should_stop=stop.is_set, recording=False)
    except BaseException:
        recording.cancel()
        raise
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    runs.update_run(run_dir, state="finished" if stats["ended_by"] == "duration" else "stopped")
    # the network's objects live until the process ends: frozen, the collector walks them no
    # more (not in the collections of the summary, not in the exit's)
    gc.freeze()
    from axebot.plot_cli import summary_then_plots
    summary_then_plots(run_dir, say, json_summary, recording=recording)
    say(f"  real-time factor {stats['real_time_factor']:g} ({stats['rounds_per_virtual_s']:g} rounds per virtual s)")
    return 0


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
