"""``axebot compose [--network NAME|FILE] [--robots N]``: the compose file of a network.

One service per node of the network's description (a fleet's every robot's), the hub
(router, time master and media) and the set-up service that prepares the run directory,
as ``compose.yaml`` in the repository is (it is this command's output for AxeBot, and a
test holds it so). The hub listens for the nodes on its compose-network address only, over
TLS with the run's own certificates; each node finds it through ``AXEBOT_ROUTER``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from axebot import networks
from network import fleet
from network.errors import UserError
from network.topology import Topology

HEADER = """\
# The emulated {title} network as services: the processes `axebot up` starts, one container
# each, on the compose network. The hub's router listens on its container's loopback and, for
# the nodes, on its compose-network address only (tls/hub:PORT, TLS with the run's own
# certificates); each node finds it through AXEBOT_ROUTER. Nothing is published on the host
# unless you add compose.publish.yaml. docs/deploy.md has the two-machine set-up.
# Written by `{command}`.
#
#   docker compose up                                   # {scenario} scenario, real time, one host
#   AXEBOT_SPEED=max AXEBOT_DURATION=20 docker compose up
#   docker compose --profile relay up                   # plus a relay router for another site
#
# On a second host, with a copy of runs/compose (credentials/, tls/ca.pem, scenario.json,
# network.json):
#   AXEBOT_ROUTER=tls/HUB_HOST_ADDRESS:7448 docker compose up --no-deps {example}
#
# The tests (tests/test_compose.py) parse this file and run every service's command
# locally, with its environment and health check, because this machine has no Docker engine.
x-image: &image
  build: .
  image: axebot-emulator:latest
  working_dir: /work
  volumes:
    - ./runs:/work/runs

x-node: &node
  <<: *image
  environment:
    AXEBOT_ROUTER: ${{AXEBOT_ROUTER:-tls/hub:7448}}
  depends_on:
    hub:
      condition: service_healthy
  # a node on another host may come up before the hub does: it exits non-zero and is retried
  restart: on-failure

services:
  prepare:
    <<: *image
    command: >-
      axebot prepare --scenario ${{AXEBOT_SCENARIO:-{scenario}}}{network}{robots} --run-dir runs/compose --run-id compose
      --router tcp/127.0.0.1:${{AXEBOT_ZENOH_PORT:-7447}} --socketcand-port ${{AXEBOT_CAN_PORT:-29536}}
      --listen tls/${{AXEBOT_HUB_LISTEN:-hub}}:${{AXEBOT_TLS_PORT:-7448}}
      --tls-name ${{AXEBOT_PUBLISH_ADDRESS:-hub}}
      --relay-listen ${{AXEBOT_RELAY_LISTEN:-tls/relay:7448}}

  hub:
    <<: *image
    depends_on:
      prepare:
        condition: service_completed_successfully
    command: >-
      python -m network.hub --role hub --run-dir runs/compose
      --router tcp/127.0.0.1:${{AXEBOT_ZENOH_PORT:-7447}} --socketcand-port ${{AXEBOT_CAN_PORT:-29536}}
      --speed ${{AXEBOT_SPEED:-1}} --duration ${{AXEBOT_DURATION:-0}} --attach-timeout ${{AXEBOT_ATTACH_TIMEOUT_S:-{attach}}}
    healthcheck:
      test: ["CMD", "python", "-m", "network.health", "--run-dir", "runs/compose"]
      interval: 2s
      timeout: 10s
      retries: 30
      start_period: 5s
"""

NODE = """
  {role}:
    <<: *node
    command: python -m network.node_process --role {name}{robot} --run-dir runs/compose
"""

RELAY = """
  # A router for a second site (router to router): that site's nodes set
  # AXEBOT_ROUTER=tls/relay:7448, the relay joins the hub over TLS.
  relay:
    <<: *image
    profiles: ["relay"]
    depends_on:
      hub:
        condition: service_healthy
    restart: on-failure
    command: >-
      python -m network.relay --run-dir runs/compose --listen ${AXEBOT_RELAY_LISTEN:-tls/relay:7448}
      --connect ${AXEBOT_HUB_ROUTER:-tls/hub:7448}
"""
ATTACH_S_PER_ROBOT = 120     # nodes started by hand or on other hosts may take long to come up


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("compose", help="write the compose file of a network: one service per node",
                              description="Write a Docker Compose file for a network: the set-up service, the "
                                          "hub, one service per node (a fleet's every robot's) and an optional "
                                          "relay. Without -o it goes to standard output.")
    p.add_argument("--network", default=networks.DEFAULT, metavar="NAME|FILE",
                   help=f"a built-in network ({', '.join(networks.builtin_names())}) or a description file")
    p.add_argument("--robots", type=int, default=1, metavar="N", help=f"a fleet of N robots (1..{fleet.MAX_ROBOTS})")
    p.add_argument("--scenario", default="point", help="the scenario the set-up service prepares (default point)")
    p.add_argument("-o", "--output", type=Path, default=None, metavar="FILE", help="write here instead")
    p.set_defaults(func=run)


def compose_text(net: Topology, robots: int = 1, scenario: str = "point", network_arg: str | None = None) -> str:
    """The compose file's text for ``net`` with ``robots`` robots."""
    if not 1 <= robots <= fleet.MAX_ROBOTS:
        raise UserError(f"--robots {robots}: a fleet has 1..{fleet.MAX_ROBOTS} robots")
    words = ["axebot compose"]
    if network_arg is not None:
        words.append(f"--network {network_arg}")
    if robots > 1:
        words.append(f"--robots {robots}")
    roles = net.roles(robots)
    text = HEADER.format(title=net.name if net.name != "axebot" else "AxeBot", command=" ".join(words),
                         scenario=scenario, network="" if network_arg is None else f" --network {network_arg}",
                         robots="" if robots == 1 else f" --robots {robots}",
                         attach=ATTACH_S_PER_ROBOT * robots,
                         example=" ".join(net.robot_nodes))
    for role in roles:
        name, robot = net.split(role)
        text += NODE.format(role=role, name=name, robot="" if robot <= 1 else f" --robot {robot}")
    return text + RELAY


def run(args: argparse.Namespace) -> int:
    net = networks.resolve(args.network)
    text = compose_text(net, args.robots, args.scenario, None if args.network == networks.DEFAULT else args.network)
    if args.output is None:
        sys.stdout.write(text)
    else:
        args.output.write_text(text)
        print(f"wrote {args.output}: {len(net.roles(args.robots))} node services for network {net.name}"
              f"{'' if args.robots == 1 else f', {args.robots} robots'}", file=sys.stderr)
    return 0
