"""Runs one participant on grants, inline or in its own process.

The host is the only place a participant's exceptions are caught: a failure in a
window becomes ``Done.error`` with the reason, so the hub can say which node
failed and why instead of waiting on it.
"""

from __future__ import annotations

import logging
import traceback

from network.participant import Participant
from network.window import Done, Grant, decode_done, decode_grant, encode_done, encode_grant

log = logging.getLogger(__name__)


class ParticipantHost:
    def __init__(self, participant: Participant) -> None:
        self.participant = participant
        self.closed = False

    def handle(self, grant: Grant) -> Done:
        if grant.stop:
            self.close()
            return Done(grant.seq, self.participant.role)
        try:
            step = self.participant.advance(grant.t_start_ns, grant.t_end_ns, grant.inbox)
        except Exception as err:
            log.error("window [%d, %d) failed:\n%s", grant.t_start_ns, grant.t_end_ns, traceback.format_exc())
            return Done(grant.seq, self.participant.role, error=f"{type(err).__name__}: {err}")
        return Done(grant.seq, self.participant.role, step.outbox, None, step.reached_ns, step.lookahead_ns,
                    step.sample_ns)

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            self.participant.close()


class InlineTransport:
    """All participants in this process, with the same bytes as the distributed run."""

    def __init__(self, participants: list[Participant]) -> None:
        self.hosts = {p.role: ParticipantHost(p) for p in participants}

    def exchange(self, grants: dict[str, Grant]) -> dict[str, Done]:
        dones = {}
        for role, grant in grants.items():
            done = self.hosts[role].handle(decode_grant(encode_grant(grant)))
            dones[role] = decode_done(encode_done(done))
        return dones

    def dead_roles(self) -> list[str]:
        return []             # one process: nobody dies alone

    def close(self) -> None:
        for host in self.hosts.values():
            host.close()
