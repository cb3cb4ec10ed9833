"""Grants and answers sealed end to end between the hub and each node.

Zenoh's access control knows the user of the link a message came in on, not who wrote
it: a relay between sites (network/relay.py) must be allowed every key of the nodes
behind it, so a holder of the relay's credential could otherwise answer a grant as any
of them. Each node therefore has a key of its own, made with the run's credentials and
known only to the hub and that node (``credentials/<role>.json``, never in the router's
user list). Every grant the hub sends the node and every answer the node sends back
carries an HMAC-SHA256 tag (RFC 2104) under that key, bound to the direction, so a link
in between can carry or drop a window, never forge or reflect one. Replays are the
sequence numbers' job: the hub takes only the answer to the grant it is waiting on, and a
node runs a grant only once.
"""

from __future__ import annotations

import hashlib
import hmac

from network.window import ProtocolError

TAG_BYTES = 16           # HMAC-SHA256 truncated to 128 bits (RFC 2104 §5 allows half the output)
GRANT = b"grant"
DONE = b"done"


class Seal:
    """The tags of one node's windows, in both directions."""

    def __init__(self, role: str, key: bytes) -> None:
        if len(key) < 16:
            raise ValueError(f"{role}: a seal key needs at least 16 bytes")
        self.role = role
        self._key = key

    def _tag(self, direction: bytes, data: bytes) -> bytes:
        return hmac.new(self._key, direction + data, hashlib.sha256).digest()[:TAG_BYTES]

    def close(self, direction: bytes, data: bytes) -> bytes:
        """``data`` with its tag."""
        return data + self._tag(direction, data)

    def open(self, direction: bytes, sealed: bytes) -> bytes:
        """The data of a sealed message, or ProtocolError if the node's key did not seal it."""
        data, tag = sealed[:-TAG_BYTES], sealed[-TAG_BYTES:]
        if len(sealed) <= TAG_BYTES or not hmac.compare_digest(tag, self._tag(direction, data)):
            raise ProtocolError(f"a {direction.decode()} not sealed with {self.role}'s key")
        return data
