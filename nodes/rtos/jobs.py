"""A task's own account of its jobs, as firmware keeps it: each release stamped (by the
ISR that gives the semaphore, or at the wake-up of a periodic task), each completion at
the end of the loop body, the worst response and the deadline misses against its
deadline. What ``axebot status`` shows per task; the kernel trace's analysis
(``nodes/rtos/analysis.py``) is the independent check."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class JobClock:
    deadline_ns: int
    releases: int = 0
    lost_releases: int = 0
    deadline_misses: int = 0
    max_response_ns: int = 0
    _release_ns: int | None = None

    def released(self, t_ns: int) -> None:
        self.releases += 1
        self._release_ns = t_ns

    def lost(self) -> None:
        self.lost_releases += 1

    def completed(self, t_ns: int) -> None:
        if self._release_ns is None:
            return
        response = t_ns - self._release_ns
        self.max_response_ns = max(self.max_response_ns, response)
        if response > self.deadline_ns:
            self.deadline_misses += 1
        self._release_ns = None

    def status(self) -> dict[str, float | int]:
        """The task's line in a node's status (``max_response_us`` in microseconds)."""
        return {"releases": self.releases, "max_response_us": self.max_response_ns / 1000,
                "deadline_misses": self.deadline_misses, "lost_releases": self.lost_releases}
