"""Runs one participant on grants, inline or in its own process.

The host is the only place a participant's exceptions are caught: a failure in a
window becomes ``Done.error`` with the reason, so the hub can say which node
failed and why instead of waiting on it.
"""

from __future__ import annotations

import logging
import traceback

from network.participant import Participant
from network.window import CAN, ETH, INPUT, REPLY, SIGNAL, Done, Envelope, Grant, decode_done, decode_grant, encode_done, encode_grant

log = logging.getLogger(__name__)


class ParticipantHost:
    def __init__(self, participant: Participant) -> None:
        self.participant = participant
        self.closed = False

    def handle(self, grant: Grant) -> Done:
        if grant.stop:
            self.close()
            return Done(grant.seq, self.participant.role)
        inbox = [env for env in grant.inbox if self._well_formed(grant, env)]
        try:
            step = self.participant.advance(grant.t_start_ns, grant.t_end_ns, inbox)
        except Exception as err:
            log.error("window [%d, %d) failed:\n%s", grant.t_start_ns, grant.t_end_ns, traceback.format_exc())
            return Done(grant.seq, self.participant.role, error=f"{type(err).__name__}: {err}")
        return Done(grant.seq, self.participant.role, step.outbox, None, step.reached_ns, step.lookahead_ns,
                    step.sample_ns)

    def _well_formed(self, grant: Grant, env: Envelope) -> bool:
        """An envelope the participant's code can take apart; any other is counted and dropped
        here, once, for every participant (their own checks are of the content)."""
        problem = envelope_problem(env, grant.t_start_ns, grant.t_end_ns)
        if problem is not None:
            self.participant.malformed.drop("envelope", grant.t_start_ns, problem)
        return problem is None

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            self.participant.close()


class InlineTransport:
    """All participants in this process, with the same bytes as the distributed run."""

    def __init__(self, participants: list[Participant]) -> None:
        self.hosts = {p.role: ParticipantHost(p) for p in participants}
        self._dead: list[str] = []

    def exchange(self, grants: dict[str, Grant]) -> dict[str, Done]:
        dones = {}
        for role, grant in grants.items():
            done = self.hosts[role].handle(decode_grant(encode_grant(grant)))
            try:
                dones[role] = decode_done(encode_done(done))
            except (OverflowError, TypeError, ValueError) as err:
                # an answer msgpack cannot carry: a node process would die on it (a lost node)
                log.error("%s: its answer does not encode (%s): lost, as its process would be", role, err)
                self._dead.append(role)
        return dones

    def dead_roles(self) -> list[str]:
        """Those whose answer could not be sent (one process: nobody else dies alone)."""
        return list(self._dead)

    def close(self) -> None:
        for host in self.hosts.values():
            host.close()


def _int(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _can_payload(p) -> bool:
    if not (isinstance(p, (list, tuple)) and len(p) == 5):
        return False
    can_id, extended, remote, dlc, data = p
    return (_int(can_id) and isinstance(extended, bool) and isinstance(remote, bool) and _int(dlc)
            and isinstance(data, bytes) and 0 <= can_id <= (0x1FFFFFFF if extended else 0x7FF)
            and 0 <= dlc <= 8 and len(data) <= 8)


PAYLOAD_CHECKS = {
    CAN: _can_payload,
    ETH: lambda p: (isinstance(p, (list, tuple)) and len(p) == 3 and isinstance(p[0], str)
                    and isinstance(p[1], str) and isinstance(p[2], bytes)),
    # [pin, value] at a wired node; [pin, value, robot] at the world's (network/media.py)
    SIGNAL: lambda p: isinstance(p, (list, tuple)) and len(p) in (2, 3) and isinstance(p[0], str),
    INPUT: lambda p: isinstance(p, (list, tuple)) and len(p) == 2 and _int(p[0]),
    REPLY: lambda p: isinstance(p, (list, tuple)) and len(p) == 2 and _int(p[0]),
}


def envelope_problem(env: Envelope, t_start_ns: int, t_end_ns: int) -> str | None:
    """Why ``env`` cannot be in a grant of ``[t_start_ns, t_end_ns]`` (the world's window
    also takes its end instant), or None."""
    if not _int(env.t_ns) or not t_start_ns <= env.t_ns <= t_end_ns:
        return f"envelope time {env.t_ns!r:.40} is not an integer ns inside the window [{t_start_ns}, {t_end_ns}]"
    check = PAYLOAD_CHECKS.get(env.kind) if isinstance(env.kind, str) else None
    if check is None:
        return f"unknown envelope kind {env.kind!r:.40}"
    if not check(env.payload):
        return f"{env.kind} envelope with a payload of the wrong shape"
    return None
