"""The time-window protocol between the hub (time master) and the participants.

Each window the hub grants ``[t_start, t_end)`` with the messages delivered to the
participant in it; the participant runs its model up to ``t_end`` and answers with
what it sent. Messages carry their virtual send/delivery time in the payload:
Zenoh's own (wall-clock HLC) timestamps never order anything here.

The same encoding is used inline (one process) and distributed (Zenoh), so both
run exactly the same bytes through the same code.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, NamedTuple

import msgpack

# message kinds crossing the hub
CAN = "can"        # payload: [arbitration_id, is_extended, is_remote, dlc, data]
ETH = "eth"        # payload: [src, dst, bytes]
SIGNAL = "sig"     # payload: {signal_name: value}: wires between plant and PSoC pins


class Envelope(NamedTuple):
    t_ns: int
    kind: str
    payload: Any


@dataclass
class Grant:
    seq: int
    t_start_ns: int
    t_end_ns: int
    inbox: list[Envelope] = field(default_factory=list)
    stop: bool = False


@dataclass
class Done:
    seq: int
    role: str
    outbox: list[Envelope] = field(default_factory=list)
    error: str | None = None


def encode_grant(grant: Grant) -> bytes:
    return msgpack.packb([grant.seq, grant.t_start_ns, grant.t_end_ns,
                          [tuple(e) for e in grant.inbox], grant.stop])


def decode_grant(data: bytes) -> Grant:
    seq, t0, t1, inbox, stop = msgpack.unpackb(data)
    return Grant(seq, t0, t1, [Envelope(*e) for e in inbox], stop)


def encode_done(done: Done) -> bytes:
    return msgpack.packb([done.seq, done.role, [tuple(e) for e in done.outbox], done.error])


def decode_done(data: bytes) -> Done:
    seq, role, outbox, error = msgpack.unpackb(data)
    return Done(seq, role, [Envelope(*e) for e in outbox], error)
