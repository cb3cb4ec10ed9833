"""The hub process: Zenoh router, time master, CAN bus and Ethernet link.

``python -m network.hub --role hub ...`` is started by ``axebot up``. It opens
the run's Zenoh router (on 127.0.0.1, and on the tls/ endpoints the user named for
nodes on other hosts), builds the run's network from its description
(``network.json``), waits for every participant's liveliness token, then conducts
virtual time until the duration ends or it is told to stop.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import queue
import sys
import threading
import time
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import msgpack
import zenoh

from network import access, fleet, keys, runs, tls, topology, zenoh_config
from network.errors import UserError
from network.liveliness import AliveRoles
from network.can.socketcand import SocketcandServer
from network.can.tool_access import ToolGate, open_for_writing, write_requested
from network.can.vcan_bridge import VcanBridge
from network.conductor import ParticipantFailed
from network.hub_core import Forward, HubCore
from network.inputs_log import InputsLog
from network.media import TOOLS
from network.rate import RateGate
from network.node_process import answer_status
from network.process import base_arguments, open_session, read_scenario, resolve_endpoints, setup_logging, stop_event
from network.rounding import rounded
from network.seal import DONE, GRANT, Seal
from network.window import Done, Envelope, Grant, ProtocolError, decode_done, encode_grant
from network import run_files

ATTACH_TIMEOUT_S = 30.0
INPUT_RATE_PER_S = 20      # outside inputs one node takes a virtual second: a person, a planner at 10 Hz
INPUT_BURST = 16
SOCKETCAND_HOST_ENV = "AXEBOT_SOCKETCAND_HOST"
WINDOW_TIMEOUT_S = 30.0


class ZenohTransport:
    """Grants out on ``<prefix>/<role>/grant``, answers back on ``<prefix>/<role>/done``.

    Each role's grants and answers are sealed with its own key (network/seal.py). A
    malformed or unsealed answer is counted, logged and dropped; only an answer to the
    grant that role was sent counts."""

    def __init__(self, session: zenoh.Session, prefix: str, seals: dict[str, Seal],
                 log: logging.Logger) -> None:
        self.roles = tuple(seals)
        self._seals = seals
        self._log = log
        self.malformed = 0
        self._publishers = {
            role: session.declare_publisher(keys.grant(prefix, role), express=True,
                                            congestion_control=zenoh.CongestionControl.BLOCK)
            for role in self.roles}
        self._answers: queue.SimpleQueue = queue.SimpleQueue()
        session.declare_subscriber(keys.done(prefix), lambda s: self._answers.put((str(s.key_expr), s.payload.to_bytes())))
        self._watch = AliveRoles(session, prefix)
        self.alive = self._watch.alive
        self._watch.on_gone = lambda role: self._answers.put(None)   # a round waiting on it wakes at once

    def wait_attached(self, timeout_s: float, stopping: threading.Event) -> None:
        missing = self._watch.wait_for(self.roles, timeout_s, stopping.is_set)
        if stopping.is_set():
            raise ParticipantFailed("hub", "stopped before every node attached")
        if missing:
            raise ParticipantFailed(", ".join(missing), f"did not attach within {timeout_s:.0f} s")

    def exchange(self, grants: dict[str, Grant]) -> dict[str, Done]:
        seq = next(iter(grants.values())).seq
        for role, grant in grants.items():
            self._publishers[role].put(self._seals[role].close(GRANT, encode_grant(grant)))
        dones: dict[str, Done] = {}
        deadline = time.monotonic() + WINDOW_TIMEOUT_S
        while len(dones) < len(grants):
            try:
                answer = self._answers.get(timeout=0.1)
            except queue.Empty:
                answer = None
            if answer is None:           # a quiet 0.1 s, or a token gone
                waiting = [r for r in grants if r not in dones]
                if all(r not in self.alive for r in waiting):
                    return dones             # the others died: the conductor decides what that means
                if time.monotonic() > deadline:
                    late = [r for r in grants if r not in dones]
                    raise ParticipantFailed(late[0], f"no answer within {WINDOW_TIMEOUT_S:.0f} s")
                continue
            key, payload = answer
            try:
                seal = self._seals.get(keys.done_role(key))
                if seal is None:
                    raise ProtocolError("an answer on no role's key")
                done = decode_done(seal.open(DONE, payload))
            except ProtocolError as err:
                self.malformed += 1
                self._log.warning("dropped a message on %s: %s", key, err)
                continue
            if done.seq == seq and done.role in grants and key.endswith(f"/{done.role}/done"):
                dones[done.role] = done
        return dones

    def dead_roles(self) -> list[str]:
        return [role for role in self.roles if role not in self.alive]


@dataclass(frozen=True)
class HubOptions:
    """What a hub is started with (``python -m network.hub``'s options)."""

    run_dir: Path
    key_prefix: str
    speed: float | None = 1.0             # virtual s per wall s; None: as fast as possible
    duration: float | None = None         # virtual s; None or 0: until stopped
    socketcand_port: int = 0              # 0: any free loopback port
    vcan: str | None = None
    hold: bool = False                    # wait at t = 0, then where a client says
    socketcand_host: str = "127.0.0.1"    # another address only where the user named one
    attach_timeout: float = ATTACH_TIMEOUT_S
    can_write: bool = False               # tools holding the run's token may send frames

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> "HubOptions":
        return cls(args.run_dir, args.key_prefix, args.speed, args.duration, args.socketcand_port, args.vcan,
                   args.hold, args.socketcand_host, args.attach_timeout, args.can_write)


class Hub:
    def __init__(self, args: HubOptions, session: zenoh.Session, stopping: threading.Event) -> None:
        self.run_dir: Path = args.run_dir
        self.prefix: str = args.key_prefix
        self.attach_timeout = args.attach_timeout
        self.stopping = stopping
        self.log = setup_logging("hub")
        scenario = read_scenario(self.run_dir)
        self.topology = topology.read(self.run_dir)
        topology.check_types(self.topology)
        self.transport = ZenohTransport(session, self.prefix,
                                        {role: access.seal(self.run_dir, role)
                                         for role in self.topology.roles(fleet.robot_count(scenario))}, self.log)
        end_ns = int(round(args.duration * 1e9)) if args.duration else None   # 0 or none: until stopped
        # what the hub opens is closed in reverse order, also when a later step fails
        self._resources = ExitStack()
        # read-only to tools unless the user opened the bus for writing (network/can/tool_access.py)
        write_token = open_for_writing(self.run_dir, write_requested(self.run_dir, args.can_write))
        try:
            self.core = HubCore(self.topology, scenario, self.run_dir, self.transport, end_ns, args.speed,
                                self.log.warning)
            self._resources.callback(self.core.close)
            self.media, self.conductor = self.core.media, self.core.conductor
            self.socketcands = []
            for b, (bus, robot) in enumerate(self.media.bus_labels):
                # the launcher chose the first bus's port and wrote it into run.json, so tools find
                # it there; every other bus is on a free port the hub publishes
                server = SocketcandServer(host=args.socketcand_host, port=args.socketcand_port if b == 0 else 0,
                                          channel="can0", epoch_s=self.core.settings["epoch_s"],
                                          named_by_user=args.socketcand_host != "127.0.0.1",
                                          write_token=write_token)
                server.start()
                self._resources.callback(server.close)
                self.socketcands.append(server)
                self.core.add_listener(b, Forward(server.broadcast, server.broadcast_many))
            if len(self.socketcands) > 1:
                self._publish_buses()
            self.inputs = InputsLog(self.run_dir)
            self._resources.callback(self.inputs.close)
            self.tools = ToolGate(self.media, self.inputs, writable=write_token is not None)
            self.vcan = VcanBridge(args.vcan).start() if args.vcan else None
            if self.vcan is not None:
                self._resources.callback(self.vcan.close)
                self.core.add_listener(0, Forward(self.vcan.mirror), unless_from=TOOLS)
        except BaseException:
            self._resources.close()
            raise
        self.conductor.on_loss = self._node_lost
        self.conductor.before_window.append(self._admit_external)
        self.conductor.on_reply = self._reply
        self._faults: queue.Queue[zenoh.Query] = queue.Queue()
        self._status_queries: queue.Queue[zenoh.Query] = queue.Queue()
        self._inputs: queue.Queue[tuple[str, zenoh.Query]] = queue.Queue()
        self._waiting_inputs: dict[int, zenoh.Query] = {}
        self._input_ids = 0
        self._input_rate = RateGate(INPUT_RATE_PER_S, INPUT_BURST)
        self.inputs_refused = 0
        self._status_cache: tuple[int, dict[str, Any]] = (-1, {})
        self.status_snapshots = 0           # how many rounds' snapshots status queries were answered from
        session.declare_queryable(keys.status(self.prefix, "hub"), self._status_queries.put)
        session.declare_queryable(keys.can_fault(self.prefix), self._faults.put)
        # an outside input for a node enters through the time master, which gives it its instant
        for role in self.topology.input_roles(self.media.robots):
            session.declare_queryable(keys.external_input(self.prefix, role),
                                      lambda query, role=role: self._inputs.put((role, query)))
        # a held run (the Python API's Network) waits at each instant its client names
        self._holds: queue.Queue[zenoh.Query] = queue.Queue()
        if args.hold:
            self.conductor.pause_ns = 0
            session.declare_queryable(keys.hold(self.prefix), self._holds.put)

    def _bus_endpoint(self, b: int) -> dict[str, Any]:
        server = self.socketcands[b]
        return {"host": server.host, "port": server.port, "channel": "can0"}

    def _publish_buses(self) -> None:
        """Where CAN tools reach every bus (``-i axebot --bus-kwargs robot=K``, ``bus=NAME``):
        in run.json, before any node attaches, so before the launcher's own next update of the
        file. Robots 2..N's first bus under ``socketcand_robots``, every bus under ``socketcand_buses``."""
        first = self.topology.can[0].name
        robots = {str(k): self._bus_endpoint(b) for b, (bus, k) in enumerate(self.media.bus_labels)
                  if bus == first and k > 1}
        buses: dict[str, dict[str, Any]] = {}
        for b, (bus, k) in enumerate(self.media.bus_labels):
            buses.setdefault(bus, {})[str(k)] = self._bus_endpoint(b)
        try:
            runs.update_run(self.run_dir, socketcand_robots=robots, socketcand_buses=buses)
        except UserError as err:         # a run without run.json: the hub's status still names them
            self.log.warning("socketcand endpoints of the other buses: not in run.json (%s)", err)

    def _admit_external(self, t_ns: int) -> None:
        """Tool frames, fault requests, CLI inputs and status queries are handled between
        rounds, never on Zenoh's thread, at the commit horizon ``t_ns``."""
        answer_status(self._status_queries, keys.status(self.prefix, "hub"), self)
        for b, server in enumerate(self.socketcands):
            self.tools.admit(t_ns, server.drain_tool_frames(), bus_index=b)
        if self.vcan is not None:
            self.tools.admit_vcan(t_ns, self.vcan.drain())
        self._admit_inputs(t_ns)
        while True:
            try:
                query = self._faults.get_nowait()
            except queue.Empty:
                return
            try:
                request = msgpack.unpackb(query.payload.to_bytes())
                kind = request.pop("kind")
                robot = request.pop("robot", 1)
                bus = request.pop("bus", None)
                at_ns, params = self.media.buses[self.media.robot_bus(robot, bus)].inject(kind, **request)
                self.inputs.fault(at_ns, kind, params, robot, bus)
                answer = {"ok": True, "t_virtual_ns": at_ns, "kind": kind, "robot": robot}
                self.log.info("fault injected at t=%d ns: %s %s", at_ns, kind, request)
            except Exception as err:  # a bad request is answered, never fatal
                answer = {"ok": False, "error": f"{type(err).__name__}: {err}"}
            query.reply(query.key_expr, json.dumps(answer))
            query.drop()

    def _admit_inputs(self, t_ns: int) -> None:
        while True:
            try:
                role, query = self._inputs.get_nowait()
            except queue.Empty:
                return
            try:
                request = msgpack.unpackb(query.payload.to_bytes()) if query.payload else {}
            except Exception as err:  # whatever a client sends, it gets an answer
                query.reply(query.key_expr, json.dumps({"ok": False, "error": f"input does not decode: {err}"}))
                query.drop()
                continue
            if not self._input_rate.admit(role, t_ns):
                self.inputs_refused += 1
                query.reply(query.key_expr, json.dumps({"ok": False, "error": (
                    f"refused: {role} takes at most {INPUT_RATE_PER_S} outside inputs a virtual second "
                    f"(a burst of {INPUT_BURST}); this one came too soon after the others")}))
                query.drop()
                continue
            self._input_ids += 1
            self._waiting_inputs[self._input_ids] = query
            self.media.submit_input(t_ns, role, self._input_ids, request)

    def _node_lost(self, role: str, t_ns: int, reason: str) -> None:
        """A hardware fault of ``role``: said in the log and in failure.json at once."""
        self.log.error("%s: %s at t=%.6f s; the run goes on without it", role, reason, t_ns / 1e9)
        lost = [{"role": r, "t_virtual_s": t / 1e9} for r, t in self.conductor.lost.items()]
        write_failure(self.run_dir, role, reason, t_ns, run_goes_on=True, lost=lost)

    def _reply(self, role: str, env: Envelope) -> None:
        """A node's answer to an outside input: back to the client that asked."""
        try:
            request_id, answer = env.payload
            query = self._waiting_inputs.pop(request_id)
        except (KeyError, TypeError, ValueError):
            self.log.warning("t=%d ns: %s answered an input nobody asked for", env.t_ns, role)
            return
        if isinstance(answer, dict) and answer.get("ok") and answer.get("cmd") in answer:
            self.inputs.command(answer["t_virtual_ns"], answer["cmd"], answer[answer["cmd"]],
                                self.topology.split(role)[1])
        query.reply(query.key_expr, json.dumps(answer))
        query.drop()

    def status(self) -> dict[str, Any]:
        """What the hub reports, computed once a round: a flood of status queries is answered
        from one snapshot instead of slowing virtual time."""
        c = self.conductor
        if self._status_cache[0] == c.seq:
            return self._status_cache[1]
        out = c.status()
        first = self.topology.can[0].name if self.topology.can else None
        for b, (bus, k) in enumerate(self.media.bus_labels):
            if k > 1 and bus == first:
                out["robots"][str(k)]["socketcand"] = self._bus_endpoint(b)
        out = {**out, "robots_in_fleet": self.media.robots, "network": self.topology.name,
               "socketcand": self._bus_endpoint(0) if self.socketcands else None,
               "tool_frames": self.tools.status(self.socketcands), "inputs_refused": self.inputs_refused,
               "malformed_dones": self.transport.malformed,
               "held_at_s": c.pause_ns / 1e9 if c.pause_ns is not None and c.finished() else None}
        self.status_snapshots += 1
        out["status_snapshots"] = self.status_snapshots
        self._status_cache = (c.seq, out)
        return out

    def _hold(self) -> None:
        """Held at ``pause_ns``: answer status, admit inputs, and wait for the client to
        name the next instant (``{"until_ns": T}``, T past the hold) or to let go (``{}``)."""
        c = self.conductor
        while not self.stopping.is_set():
            self._admit_external(c.commit_ns())
            try:
                query = self._holds.get(timeout=0.02)
            except queue.Empty:
                continue
            try:
                request = msgpack.unpackb(query.payload.to_bytes()) if query.payload else {}
                until = request.get("until_ns") if isinstance(request, dict) else request
                if until is not None and (isinstance(until, bool) or not isinstance(until, int)
                                          or until <= c.horizon_ns):
                    raise ValueError(f"until_ns must be an integer past the hold at {c.horizon_ns} ns")
                answer = {"ok": True, "t_virtual_ns": c.t_ns, "until_ns": until}
            except Exception as err:  # a bad request is answered, never fatal
                query.reply(query.key_expr, json.dumps({"ok": False, "error": f"{type(err).__name__}: {err}"}))
                query.drop()
                continue
            query.reply(query.key_expr, json.dumps(answer))
            query.drop()
            c.pause_ns = until
            return

    def run(self) -> int:
        self.transport.wait_attached(self.attach_timeout, self.stopping)
        self.log.info("all nodes attached; conducting (event-driven windows)")
        reason = self.conductor.run(should_stop=self.stopping.is_set, hold=self._hold)
        stats = rounded({**self.status(), "ended_by": reason})
        stats.pop("status_snapshots")      # how often the run was watched is not a result of the run
        # written before the nodes are told to stop: a node that exits now ends a run the hub recorded
        runs.write_atomic(self.run_dir / run_files.HUB_STATS, json.dumps(stats, indent=2, sort_keys=True) + "\n")
        # the nodes close their files at the same instant, whatever ended the run
        self.conductor.stop_participants()
        self.conductor.profile.write(self.run_dir / "profile" / "hub.json")
        self.log.info("%s at t=%.3f s (real-time factor %.2f)", reason, stats["t_virtual_s"],
                      stats["real_time_factor"])
        return 0

    def close(self) -> None:
        for query in self._waiting_inputs.values():   # a client whose input never ran still hears why
            query.reply(query.key_expr, json.dumps({"ok": False, "error": "the run ended before the input"}))
            query.drop()
        self._waiting_inputs.clear()
        self._resources.close()


PARENT_POLL_S = 0.2


def watch_launcher(run_dir: Path, stopping: threading.Event) -> threading.Event:
    """Set (and ``stopping`` with it) when the launcher that started this hub is gone (a
    ``kill -9`` of ``axebot up``): the hub then ends the run as on SIGTERM, so no node is left
    running under PID 1. A run without a launcher (compose.yaml, processes started by hand) is
    not watched."""
    gone = threading.Event()
    parent = os.getppid()
    try:
        launcher = runs.read_run(run_dir).data.get("launcher_pid")
    except UserError:
        launcher = None
    if launcher != parent:
        return gone

    def watch() -> None:
        while not stopping.wait(PARENT_POLL_S):
            if os.getppid() != parent:          # re-parented: the launcher has exited
                gone.set()
                stopping.set()
                return
    threading.Thread(target=watch, name="launcher-watch", daemon=True).start()
    return gone


def write_failure(run_dir: Path, role: str, reason: str, t_ns: int | None, run_goes_on: bool,
                  lost: list | None = None) -> None:
    record = {"role": role, "reason": reason, "t_virtual_s": None if t_ns is None else t_ns / 1e9,
              "run_goes_on": run_goes_on}
    if lost:
        record["lost"] = lost
    runs.write_atomic(run_dir / run_files.FAILURE, json.dumps(record) + "\n")


def parse_speed(text: str) -> float | None:
    if text == "max":
        return None
    speed = float(text)
    if not speed > 0 or speed == float("inf"):
        raise ValueError("speed must be a positive number or 'max'")
    return speed


def main(argv: list[str] | None = None) -> int:
    parser = base_arguments("hub", "AxeBot hub: Zenoh router, time master, CAN bus, Ethernet link")
    parser.add_argument("--speed", type=parse_speed, default=1.0)
    parser.add_argument("--duration", type=float, default=None, help="virtual seconds; 0 or absent: until stopped")
    parser.add_argument("--socketcand-port", type=int, default=0, help="loopback port for CAN tools (0: any)")
    parser.add_argument("--socketcand-host", default=os.environ.get(SOCKETCAND_HOST_ENV, "127.0.0.1"),
                        help=f"the address CAN tools reach (default ${SOCKETCAND_HOST_ENV}, else 127.0.0.1); another "
                             "address only where the bus is meant to be reached from outside: reading it needs no password "
                             "(writing: --can-write and the run's token)")
    parser.add_argument("--listen", action="append", default=None, metavar="tls/ADDR:PORT",
                        help="also listen here for nodes on other hosts (repeatable; default: run.json's listen)")
    parser.add_argument("--vcan", default=None, help="also mirror the bus onto this SocketCAN interface")
    parser.add_argument("--can-write", action="store_true",
                        help="let CAN tools holding the run's token (credentials/can_token) send frames; "
                             "default: the bus is read-only to them (also run.json's \"can_write\": true)")
    parser.add_argument("--attach-timeout", type=float, default=ATTACH_TIMEOUT_S,
                        help=f"seconds to wait for every node (default {ATTACH_TIMEOUT_S:g}; nodes started by hand "
                             "on other hosts may need longer)")
    parser.add_argument("--hold", action="store_true",
                        help="wait at t = 0, and then at each instant a client names on <prefix>/hub/hold")
    args = parser.parse_args(argv)
    stopping = stop_event()
    try:
        config = hub_config(args)
    except UserError as err:
        setup_logging("hub").error("%s", err)
        write_failure(args.run_dir, "hub", str(err), None, run_goes_on=False)
        return 3
    session = open_session("hub", args.run_dir, config)
    token = hub = None
    launcher_gone = watch_launcher(args.run_dir, stopping)
    try:
        hub = Hub(HubOptions.from_args(args), session, stopping)
        # declared once the hub's queryables exist (status, inputs, hold), as a node's token is:
        # whoever sees it may ask at once; kept, since dropping undeclares
        token = session.liveliness().declare_token(keys.alive_token(args.key_prefix, "hub", str(session.info.zid())))
        code = hub.run()
        if launcher_gone.is_set():
            t_ns = hub.conductor.t_ns
            setup_logging("hub").error("the launcher is gone: the run ended at t=%.6f s", t_ns / 1e9)
            write_failure(args.run_dir, "launcher", "the launcher (axebot up) is gone; the hub ended the run",
                          t_ns, run_goes_on=False)
            runs.update_run(args.run_dir, state="stopped")
        return code
    except Exception as err:
        role, reason = (err.role, err.reason) if isinstance(err, ParticipantFailed) else ("hub", f"{err}")
        if launcher_gone.is_set():
            role, reason = "launcher", "the launcher (axebot up) is gone; the hub stopped the run"
        setup_logging("hub").error("%s: %s", role, reason)
        t_ns = hub.conductor.clocks[role].reached_ns if hub is not None and role in hub.conductor.clocks else None
        write_failure(args.run_dir, role, reason, t_ns, run_goes_on=False)
        return 3
    finally:
        if hub is not None:
            hub.close()
        if token is not None:
            token.undeclare()
        session.close()
        _mark_prepared_run_ended(args.run_dir)


def hub_config(args: Any) -> zenoh.Config:
    """The router: the hub's own loopback endpoint, plus the endpoints named for other
    hosts (each tls/, served with the run's hub certificate)."""
    # the hub's --router is its own loopback listener, never a node's view of it
    resolve_endpoints(args, env={})
    if not args.router.startswith("tcp/127.0.0.1:"):
        raise UserError(f"--router {args.router}: the hub's own endpoint is tcp/127.0.0.1:<port>; "
                        "name the others with --listen tls/ADDR:PORT")
    if args.listen is None:
        listen = runs.read_run(args.run_dir).data.get("listen") or []
        args.listen = [e for e in listen if isinstance(e, str)]
    server = tls.server_files(args.run_dir, "hub") if any(map(zenoh_config.is_tls, args.listen)) else None
    return zenoh_config.router_config(args.router, access.dictionary_file(args.run_dir),
                                      access.acl(args.key_prefix, *access.run_roles(args.run_dir),
                                                 relay=access.has_relay(args.run_dir)),
                                      listen=args.listen, server_tls=server)


def _mark_prepared_run_ended(run_dir: Path) -> None:
    """A run without a launcher (compose.yaml) is ended by its hub."""
    try:
        if runs.read_run(run_dir).data.get("launcher_pid") is None:
            runs.update_run(run_dir, state="finished")
    except Exception:  # a missing or foreign run.json is not the hub's to fix
        pass


if __name__ == "__main__":
    sys.exit(main())
