"""What a node drops because it does not decode: counted by kind, logged with its virtual time.

Every node keeps one of these (``Participant.malformed``) and
reports it in its ``axebot status`` answer, so a hostile or broken sender shows up where
a user looks instead of only in a log. The log has the first ``LOG_FIRST`` of each kind,
then one line at each power of ten of its count: a flood costs a few lines, not one per
message, and the count stays exact in the status.
"""

from __future__ import annotations

import logging
from typing import Any

log = logging.getLogger(__name__)
LOG_FIRST = 10


class MalformedCount:
    def __init__(self, role: str) -> None:
        self.role = role
        self.by_kind: dict[str, int] = {}
        self.last: dict[str, Any] | None = None

    @property
    def total(self) -> int:
        return sum(self.by_kind.values())

    def drop(self, kind: str, t_ns: int, reason: str, logged: bool = True) -> None:
        """One message of ``kind`` dropped at virtual ``t_ns``; ``logged=False`` where the
        code that refused it has already logged it with its virtual time."""
        count = self.by_kind[kind] = self.by_kind.get(kind, 0) + 1
        # the reason may quote hostile bytes: bounded, so a flood cannot bloat status or log
        reason = reason if len(reason) <= 200 else reason[:197] + "..."
        self.last = {"kind": kind, "t_virtual_ns": t_ns, "reason": reason}
        if logged and count <= LOG_FIRST:
            log.warning("%s t=%d ns: dropped a malformed %s: %s%s", self.role, t_ns, kind, reason,
                        " (further ones are counted, and logged at every power of ten)" if count == LOG_FIRST else "")
        elif logged and _power_of_ten(count):
            log.warning("%s t=%d ns: %d malformed %s dropped so far; the last: %s", self.role, t_ns, count, kind, reason)

    def status(self) -> dict[str, Any]:
        return {"total": self.total, "by_kind": dict(sorted(self.by_kind.items())), "last": self.last}


def _power_of_ten(n: int) -> bool:
    while n >= 10 and n % 10 == 0:
        n //= 10
    return n == 1
