"""What a node drops because it does not decode: counted by kind, each logged with its virtual time.

Every node keeps one of these (``Participant.malformed``) and
reports it in its ``axebot status`` answer, so a hostile or broken sender shows up where
a user looks instead of only in a log.
"""

from __future__ import annotations

import logging
from typing import Any

log = logging.getLogger(__name__)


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
        self.by_kind[kind] = self.by_kind.get(kind, 0) + 1
        # the reason may quote hostile bytes: bounded, so a flood cannot bloat status or log
        reason = reason if len(reason) <= 200 else reason[:197] + "..."
        self.last = {"kind": kind, "t_virtual_ns": t_ns, "reason": reason}
        if logged:
            log.warning("%s t=%d ns: dropped a malformed %s: %s", self.role, t_ns, kind, reason)

    def status(self) -> dict[str, Any]:
        return {"total": self.total, "by_kind": dict(sorted(self.by_kind.items())), "last": self.last}
