"""A Zenoh router between sites: nodes of one site connect to it, it connects to the hub.

``python -m network.relay --run-dir RUN --listen tls/ADDR:PORT --connect tls/HUB:PORT``

This is what a Zenoh deployment puts between two networks (router-to-router), here in a
few lines of the same Python binding as the hub, so nothing else needs installing; an
``eclipse/zenoh`` router with the same settings does the same (docs/deploy.md). It admits
only the run's users and holds each to its part with the run's own access-control list
(network/access.py), and joins the hub as the run's ``relay`` user, whose link may carry
what any node or tool behind it may; it knows the hub's link by the hub's certificate,
so it joins the hub only over tls/. It listens and connects only where it is told,
serves its tls/ endpoints with the run's relay certificate and checks the hub's against
the run's authority. It ends when the hub's liveliness token goes, or on SIGTERM.
"""

from __future__ import annotations

import argparse
import os
import sys
import threading
from pathlib import Path

import zenoh

from network import access, keys, runs, tls, zenoh_config
from network.errors import UserError
from network.process import ROUTER_ENV, open_session, setup_logging, stop_event


def relay_config(run_dir: Path, prefix: str, listen: list[str], hub: str, hub_name: str) -> zenoh.Config:
    if not zenoh_config.is_tls(hub):
        raise UserError(f"--connect {hub}: a relay joins the hub over tls/ADDR:PORT, which is how it knows "
                        "the hub's link (by its certificate)")
    server = tls.server_files(run_dir, "relay") if any(map(zenoh_config.is_tls, listen)) else None
    rules = access.relay_acl(prefix, hub_name, *access.run_roles(run_dir))
    return zenoh_config.router_config(listen[0], access.dictionary_file(run_dir), rules,
                                      listen=listen[1:], connect=[hub], server_tls=server, ca=tls.ca_file(run_dir),
                                      credential=access.credential(run_dir, access.RELAY))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="axebot-relay", description=__doc__.splitlines()[0])
    parser.add_argument("--role", default="relay", choices=["relay"])
    parser.add_argument("--run-dir", required=True, type=Path)
    parser.add_argument("--listen", action="append", required=True, metavar="tls/ADDR:PORT",
                        help="where this site's nodes connect (repeatable)")
    parser.add_argument("--connect", default=None, metavar="tls/HUB:PORT",
                        help=f"the hub's endpoint (default: ${ROUTER_ENV}, else the run.json router)")
    parser.add_argument("--key-prefix", default=None, help="axebot/<run-id> (default: from run.json)")
    parser.add_argument("--hub-name", default=tls.common_name("hub"),
                        help="the common name in the hub's certificate (default: the one a run makes); "
                             "give yours with your own certificates")
    args = parser.parse_args(argv)
    log = setup_logging("relay")
    stopping = stop_event()
    try:
        info = runs.read_run(args.run_dir).data
        hub = args.connect or os.environ.get(ROUTER_ENV) or info.get("router")
        prefix = args.key_prefix or info.get("key_prefix")
        config = relay_config(args.run_dir, prefix, args.listen, zenoh_config.check_endpoint(hub), args.hub_name)
    except UserError as err:
        log.error("%s", err)
        return 2
    hub_seen = threading.Event()

    def on_hub(sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.PUT:
            hub_seen.set()
        elif hub_seen.is_set():
            stopping.set()           # the run is over: a relay outliving its hub serves nobody

    session = open_session("relay", args.run_dir, config)
    try:
        session.liveliness().declare_subscriber(keys.alive(prefix, "hub"), on_hub, history=True)
        log.info("relaying %s <-> %s", ", ".join(args.listen), hub)
        while not stopping.wait(0.5):
            pass
        log.info("stopping")
    finally:
        session.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
