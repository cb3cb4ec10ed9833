"""The one place Zenoh sessions are configured: loopback only, no scouting.

Rules (reference can-and-zenoh §6.2): multicast scouting off in every session;
the hub is a router listening on exactly one ``tcp/127.0.0.1:<port>`` endpoint;
every other role is a client that listens nowhere and connects only to the hub.
Zenoh's defaults would listen on all interfaces (``tcp/[::]:7447``) and scout on
the default-route NIC, so nothing here is left to a default.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import zenoh

from network.errors import UserError

_LOOPBACK_ENDPOINT = re.compile(r"^tcp/127\.0\.0\.1:(\d{1,5})$")

# keys whose effective values are recorded in each run and checked by the tests
CHECKED_KEYS = (
    "mode",
    "listen/endpoints",
    "connect/endpoints",
    "scouting/multicast/enabled",
    "scouting/gossip/enabled",
)


def check_endpoint(endpoint: str) -> str:
    match = _LOOPBACK_ENDPOINT.match(endpoint)
    if not match or not 0 < int(match.group(1)) < 65536:
        raise UserError(f"Zenoh endpoint {endpoint!r}: only tcp/127.0.0.1:<port> is allowed on this machine")
    return endpoint


def router_config(endpoint: str, users_file: Path | None = None, acl: dict | None = None) -> zenoh.Config:
    """The hub: a router (no zenohd needed) on one loopback endpoint; with ``users_file``
    it admits only those users, with ``acl`` they may do only what it allows
    (network/access.py)."""
    config = _config("router", listen=[check_endpoint(endpoint)], connect=[])
    if users_file is not None:
        config.insert_json5("transport/auth/usrpwd/dictionary_file", json.dumps(str(users_file)))
    if acl is not None:
        config.insert_json5("access_control", json.dumps(acl))
    return config


def client_config(endpoint: str, credential: tuple[str, str] | None = None) -> zenoh.Config:
    """Every other session: a client of the hub, listening nowhere, authenticated with
    the run's ``(user, password)`` for its role."""
    config = _config("client", listen=[], connect=[check_endpoint(endpoint)])
    if credential is not None:
        config.insert_json5("transport/auth/usrpwd/user", json.dumps(credential[0]))
        config.insert_json5("transport/auth/usrpwd/password", json.dumps(credential[1]))
    # a node may start a few ms before the router accepts; retry instead of failing at once
    config.insert_json5("connect/timeout_ms", "5000")
    return config


def effective(config: zenoh.Config) -> dict[str, Any]:
    """The values Zenoh will use for the keys the loopback rule is about."""
    return {key: json.loads(config.get_json(key)) for key in CHECKED_KEYS}


def _config(mode: str, listen: list[str], connect: list[str]) -> zenoh.Config:
    config = zenoh.Config()
    config.insert_json5("mode", json.dumps(mode))
    config.insert_json5("listen/endpoints", json.dumps(listen))
    config.insert_json5("connect/endpoints", json.dumps(connect))
    config.insert_json5("scouting/multicast/enabled", "false")
    # gossip would only spread loopback locators, but nothing here needs it
    config.insert_json5("scouting/gossip/enabled", "false")
    return config
