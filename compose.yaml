# The emulated AxeBot network as services: the same five processes `axebot up` starts,
# one container each, sharing the hub's network namespace so every Zenoh endpoint stays
# on 127.0.0.1 (nothing listens on another address).
#
#   docker compose up                                   # point scenario, real time
#   AXEBOT_SPEED=max AXEBOT_DURATION=20 docker compose up
#   docker compose --profile multihost up               # plus an Eclipse Zenoh router
#
# The tests (tests/test_compose.py) parse this file and run every service's command
# locally, in dependency order, because this machine has no Docker engine.
x-node: &node
  build: .
  image: axebot-emulator:latest
  working_dir: /work
  volumes:
    - ./runs:/work/runs
  network_mode: "service:hub"
  depends_on:
    hub:
      condition: service_started

services:
  prepare:
    build: .
    image: axebot-emulator:latest
    working_dir: /work
    volumes:
      - ./runs:/work/runs
    command: >-
      axebot prepare --scenario ${AXEBOT_SCENARIO:-point} --run-dir runs/compose --run-id compose
      --router tcp/127.0.0.1:${AXEBOT_ZENOH_PORT:-7447} --socketcand-port ${AXEBOT_CAN_PORT:-29536}

  hub:
    build: .
    image: axebot-emulator:latest
    working_dir: /work
    volumes:
      - ./runs:/work/runs
    depends_on:
      prepare:
        condition: service_completed_successfully
    command: >-
      python -m network.hub --role hub --run-dir runs/compose --key-prefix axebot/compose
      --router tcp/127.0.0.1:${AXEBOT_ZENOH_PORT:-7447} --socketcand-port ${AXEBOT_CAN_PORT:-29536}
      --speed ${AXEBOT_SPEED:-1} --duration ${AXEBOT_DURATION:-0}

  plant:
    <<: *node
    command: >-
      python -m plant --role plant --run-dir runs/compose --key-prefix axebot/compose
      --router tcp/127.0.0.1:${AXEBOT_ZENOH_PORT:-7447}

  psoc:
    <<: *node
    command: >-
      python -m nodes.psoc --role psoc --run-dir runs/compose --key-prefix axebot/compose
      --router tcp/127.0.0.1:${AXEBOT_ZENOH_PORT:-7447}

  mbed:
    <<: *node
    command: >-
      python -m nodes.mbed --role mbed --run-dir runs/compose --key-prefix axebot/compose
      --router tcp/127.0.0.1:${AXEBOT_ZENOH_PORT:-7447}

  netpc:
    <<: *node
    command: >-
      python -m nodes.netpc --role netpc --run-dir runs/compose --key-prefix axebot/compose
      --router tcp/127.0.0.1:${AXEBOT_ZENOH_PORT:-7447}

  # For nodes on other hosts: an Eclipse Zenoh router that peers with the hub. It listens
  # only where AXEBOT_ZENOH_BRIDGE says (loopback by default); point it at a host address
  # only on a network you own.
  zenoh:
    image: eclipse/zenoh:1.10.2
    profiles: ["multihost"]
    network_mode: "service:hub"
    depends_on:
      hub:
        condition: service_started
    command: >-
      --no-multicast-scouting --listen ${AXEBOT_ZENOH_BRIDGE:-tcp/127.0.0.1:7448}
      --connect tcp/127.0.0.1:${AXEBOT_ZENOH_PORT:-7447}
