# The emulated AxeBot network as services: the processes `axebot up` starts, one container
# each, on the compose network. The hub's router listens on its container's loopback and, for
# the nodes, on its compose-network address only (tls/hub:PORT, TLS with the run's own
# certificates); each node finds it through AXEBOT_ROUTER. Nothing is published on the host
# unless you add compose.publish.yaml. docs/deploy.md has the two-machine set-up.
# Written by `axebot compose`.
#
#   docker compose up                                   # point scenario, real time, one host
#   AXEBOT_SPEED=max AXEBOT_DURATION=20 docker compose up
#   docker compose --profile relay up                   # plus a relay router for another site
#
# On a second host, with a copy of runs/compose (credentials/, tls/ca.pem, scenario.json,
# network.json):
#   AXEBOT_ROUTER=tls/HUB_HOST_ADDRESS:7448 docker compose up --no-deps psoc mbed netpc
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
    AXEBOT_ROUTER: ${AXEBOT_ROUTER:-tls/hub:7448}
  depends_on:
    hub:
      condition: service_healthy
  # a node on another host may come up before the hub does: it exits non-zero and is retried
  restart: on-failure

services:
  prepare:
    <<: *image
    command: >-
      axebot prepare --scenario ${AXEBOT_SCENARIO:-point} --run-dir runs/compose --run-id compose
      --router tcp/127.0.0.1:${AXEBOT_ZENOH_PORT:-7447} --socketcand-port ${AXEBOT_CAN_PORT:-29536}
      --listen tls/${AXEBOT_HUB_LISTEN:-hub}:${AXEBOT_TLS_PORT:-7448}
      --tls-name ${AXEBOT_PUBLISH_ADDRESS:-hub}
      --relay-listen ${AXEBOT_RELAY_LISTEN:-tls/relay:7448}

  hub:
    <<: *image
    depends_on:
      prepare:
        condition: service_completed_successfully
    command: >-
      python -m network.hub --role hub --run-dir runs/compose
      --router tcp/127.0.0.1:${AXEBOT_ZENOH_PORT:-7447} --socketcand-port ${AXEBOT_CAN_PORT:-29536}
      --speed ${AXEBOT_SPEED:-1} --duration ${AXEBOT_DURATION:-0} --attach-timeout ${AXEBOT_ATTACH_TIMEOUT_S:-120}
    healthcheck:
      test: ["CMD", "python", "-m", "network.health", "--run-dir", "runs/compose"]
      interval: 2s
      timeout: 10s
      retries: 30
      start_period: 5s

  plant:
    <<: *node
    command: python -m network.node_process --role plant --run-dir runs/compose

  psoc:
    <<: *node
    command: python -m network.node_process --role psoc --run-dir runs/compose

  mbed:
    <<: *node
    command: python -m network.node_process --role mbed --run-dir runs/compose

  netpc:
    <<: *node
    command: python -m network.node_process --role netpc --run-dir runs/compose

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
