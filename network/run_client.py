"""A user's command talking to a live run: one Zenoh client, one way to ask.

``axebot goal``, ``axebot status`` and ``axebot can fault`` connect only to the run's
hub endpoint (``network.zenoh_config.client_config``; from another host, the one in
``$AXEBOT_ROUTER``) and turn every way that can fail — the hub gone, nobody answering —
into one line for the user.
"""

from __future__ import annotations

import json
import os
from typing import Any

import zenoh

from network import access, keys
from network.errors import UserError
from network.process import ROUTER_ENV, client_config_for
from network.runs import RunInfo

QUERY_TIMEOUT_S = 5.0


def connect(info: RunInfo) -> zenoh.Session:
    router = os.environ.get(ROUTER_ENV) or info.router
    try:
        return zenoh.open(client_config_for(info.run_dir, router, access.TOOLS))
    except zenoh.ZError as err:
        raise UserError(f"run {info.run_id}: cannot reach its hub at {router} ({err}); "
                        "is the run still up?") from None


def ask(session: zenoh.Session, selector: str, payload: bytes | None = None) -> dict[str, Any]:
    """Every JSON answer to a query, by the key it was given on."""
    answers = {}
    for reply in session.get(selector, payload=payload, timeout=QUERY_TIMEOUT_S):
        if reply.ok is not None:
            answers[str(reply.ok.key_expr)] = json.loads(reply.ok.payload.to_bytes())
    return answers


def alive_roles(session: zenoh.Session, selector: str) -> set[str]:
    return {keys.alive_role(r.ok.key_expr)[0]
            for r in session.liveliness().get(selector, timeout=QUERY_TIMEOUT_S) if r.ok is not None}
