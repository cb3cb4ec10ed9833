"""Where a process's wall time goes, by part, for the network benchmark.

Not part of any run's result: the figures are wall clock, so they differ from run to
run; each process writes its own ``runs/<id>/profile/<role>.json`` when it stops.
"""

from __future__ import annotations

import json
import time
from pathlib import Path


class WallProfile:
    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}
        self.windows = 0
        self._start = time.perf_counter()

    def add(self, name: str, since: float) -> float:
        """Count the time from ``since`` (a ``time.perf_counter()``) under ``name``; returns now."""
        now = time.perf_counter()
        self.seconds[name] = self.seconds.get(name, 0.0) + now - since
        return now

    def as_dict(self) -> dict:
        return {"wall_s": time.perf_counter() - self._start, "windows": self.windows,
                "parts_s": {k: round(v, 6) for k, v in sorted(self.seconds.items())}}

    def write(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(self.as_dict(), indent=2) + "\n")
