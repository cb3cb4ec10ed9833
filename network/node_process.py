"""The process around one participant: Zenoh client, grants in, done out.

Start-up order matters: the grant subscriber and the status queryable exist
before the liveliness token is declared, so a hub that sees the token can grant
the first window at once.

Zenoh delivers queries on its own thread; the participant is only ever touched by
the main loop, which answers status queries between windows. A status answer is
therefore one consistent snapshot at a window boundary. Outside inputs (CLI goals)
reach a participant only through the hub, inside a grant, at the instant the hub
gave them.
"""

from __future__ import annotations

import json
import queue
import sys
import time

import zenoh

from network import access, fleet, keys, topology
from network.errors import ConfigError, UserError
from network.host import ParticipantHost
from network.malformed import MalformedCount
from network.process import (base_arguments, client_config_for, open_session, read_scenario, resolve_endpoints,
                             setup_logging, stop_event)
from network.profile import WallProfile
from network.seal import DONE, GRANT
from network.window import ProtocolError, decode_grant, encode_done

POLL_S = 0.05


def main(node: str | None = None, argv: list[str] | None = None) -> int:
    """Run one node of the run's network in this process (``--role NODE [--robot K]``;
    ``node`` fixes the role, as a node package's own ``__main__`` may)."""
    parser = base_arguments(None, "One node of an emulated network: its participant under the hub's grants")
    argv = sys.argv[1:] if argv is None else argv
    args = parser.parse_args(argv if node is None or "--role" in argv else ["--role", node, *argv])
    if node is not None and args.role != node:
        parser.error(f"--role {args.role}: this command runs node {node}")
    try:
        net = topology.read(args.run_dir)
        spec = net.node(args.role) if args.role in (n.name for n in net.nodes) else None
    except ConfigError as err:
        setup_logging(args.role).error("%s", err)
        return 2
    role = args.role if spec is None or spec.shared else net.role(args.role, args.robot)
    log = setup_logging(role)
    if spec is None:
        log.error("network %s has no node %r (its nodes: %s)", net.name, args.role,
                  ", ".join(n.name for n in net.nodes))
        return 2
    try:
        resolve_endpoints(args)
    except UserError as err:
        log.error("%s", err)
        return 2
    stopping = stop_event()
    scenario = read_scenario(args.run_dir)
    robots = fleet.robot_count(scenario)
    if not 1 <= args.robot <= (1 if spec.shared else robots):
        log.error("--robot %d: %s", args.robot, f"this run's fleet has robots 1..{robots}" if not spec.shared
                  else f"node {spec.name} is shared by the whole fleet: it takes no --robot")
        return 2
    try:
        participant = topology.build(net, role, scenario, args.run_dir)
    except ConfigError as err:
        log.error("%s", err)
        return 2
    host = ParticipantHost(participant)
    grants: queue.SimpleQueue[bytes] = queue.SimpleQueue()
    status_queries: queue.Queue[zenoh.Query] = queue.Queue()
    hub_gone = stopping  # the hub vanishing ends this node exactly like SIGTERM
    prefix = args.key_prefix
    status_key = keys.status(prefix, role)
    token = None

    try:
        seal = access.seal(args.run_dir, role)
    except UserError as err:
        log.error("%s", err)
        return 2
    last_seq = -1
    session = open_session(role, args.run_dir, client_config_for(args.run_dir, args.router, role))
    try:
        session.declare_subscriber(keys.grant(prefix, role), lambda s: grants.put(s.payload.to_bytes()))
        done_pub = session.declare_publisher(keys.done(prefix, role), express=True,
                                             congestion_control=zenoh.CongestionControl.BLOCK)
        session.declare_queryable(status_key, status_queries.put)
        session.liveliness().declare_subscriber(
            keys.alive(prefix, "hub"),
            lambda s: hub_gone.set() if s.kind == zenoh.SampleKind.DELETE else None)
        token_key = keys.alive_token(prefix, role, str(session.info.zid()))
        token = session.liveliness().declare_token(token_key)  # undeclared when dropped
        log.info("ready: %s", token_key)
        t_ns = 0
        profile = WallProfile()      # where this process's wall time goes (benchmarks/bench_network.py)
        while not stopping.is_set():
            answer_status(status_queries, status_key, participant)
            t0 = time.perf_counter()
            try:
                data = grants.get(timeout=POLL_S)
            except queue.Empty:
                continue
            finally:
                t0 = profile.add("wait", t0)
            try:
                grant = decode_grant(seal.open(GRANT, data))
                if grant.seq <= last_seq:
                    raise ProtocolError(f"grant {grant.seq} again (ran {last_seq} already)")
            except ProtocolError as err:      # not from the hub's conductor: dropped
                participant.malformed.drop("grant", t_ns, str(err))
                continue
            last_seq = grant.seq
            t0 = profile.add("codec", t0)
            done = host.handle(grant)
            t0 = profile.add("model", t0)
            try:
                data = encode_done(done)
            except (OverflowError, TypeError, ValueError) as err:
                # an answer msgpack cannot carry: this node leaves, a lost node to the hub
                log.error("t=%d ns: the answer does not encode (%s); leaving the run", grant.t_end_ns, err)
                break
            t0 = profile.add("codec", t0)
            done_pub.put(seal.close(DONE, data))
            profile.add("zenoh_put", t0)
            profile.windows += 1
            t_ns = grant.t_end_ns
            if grant.stop or done.error:
                break
        log.info("stopping at t=%d ns", t_ns)
        profile.write(args.run_dir / "profile" / f"{role}.json")
    finally:
        host.close()
        if token is not None:
            token.undeclare()
        session.close()
    return 0


def answer_status(queries: "queue.Queue[zenoh.Query]", key: str, participant) -> None:
    """Answer every waiting status query from one status (a flood costs one, not one per
    query); one that carries a payload (a status query takes none) is refused with a reason
    and, on a node, counted as malformed."""
    counter: MalformedCount | None = getattr(participant, "malformed", None)
    text: str | None = None
    while True:
        try:
            query = queries.get_nowait()
        except queue.Empty:
            return
        if query.payload is not None and len(query.payload.to_bytes()) > 0:
            if counter is not None:
                # a query has no virtual time: it is counted at the node's own instant
                counter.drop("status_query", _node_time_ns(participant), "a status query takes no payload")
            query.reply(key, json.dumps({"ok": False, "error": "a status query takes no payload"}))
            text = None                  # the malformed count in the status has changed
        else:
            if text is None:
                answer = participant.status()
                if counter is not None:
                    answer["malformed"] = counter.status()
                text = json.dumps(answer)
            query.reply(key, text)
        query.drop()


def _node_time_ns(participant) -> int:
    try:
        return int(round(participant.status()["t_virtual_s"] * 1e9))
    except (KeyError, TypeError, ValueError):
        return 0


if __name__ == "__main__":
    sys.exit(main())
