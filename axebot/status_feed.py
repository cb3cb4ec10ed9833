"""What the live views of ``axebot up`` read: the run's status, asked again and again.

One Zenoh client session of the run's ``tools`` user (the same as ``axebot status``)
queries every role's status every ``period_s`` of wall time on its own thread and
keeps the newest answer; the terminal panel and the web view read ``latest`` and
never wait for Zenoh. The status queries are answered between two windows, so
watching a run does not change what it computes. ``send_goal`` goes over the same
session, down the path ``axebot goal`` takes.
"""

from __future__ import annotations

import threading
import time
from typing import Any, Callable

import zenoh

from axebot.client import gather_status, send_goal
from network.errors import UserError
from network.run_client import connect
from network.runs import RunInfo

PERIOD_S = 0.2


class StatusFeed:
    def __init__(self, info: RunInfo, period_s: float = PERIOD_S) -> None:
        self.info = info
        self.period_s = period_s
        self.latest: dict[str, Any] | None = None
        self.updates = 0                  # how many answers have come: a view redraws on change
        self.listeners: list[Callable[[dict[str, Any]], None]] = []
        self._session = connect(info)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._poll, name="status-feed", daemon=True)

    def start(self) -> "StatusFeed":
        self._thread.start()
        return self

    def _poll(self) -> None:
        while not self._stop.is_set():
            started = time.monotonic()
            try:
                status = gather_status(self._session, self.info)
            except (zenoh.ZError, ValueError, OSError):
                status = None
            # no hub answer: the run is ending (or the hub is lost); the views keep the last answer
            if status is not None and status.get("t_virtual_s") is not None and not self._stop.is_set():
                self.latest = status
                self.updates += 1
                for listener in self.listeners:
                    listener(status)
            self._stop.wait(max(0.0, self.period_s - (time.monotonic() - started)))

    def send_goal(self, goal: tuple[float, float, float], robot: int = 1) -> dict[str, Any]:
        """Robot ``robot``'s NetPC's answer to a goal, or a UserError saying why there is none."""
        try:
            return send_goal(self._session, self.info, goal, robot)
        except zenoh.ZError as err:
            raise UserError(f"run {self.info.run_id}: the hub did not take the goal ({err})") from None

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            # a status round waits at most one query timeout; the run is ending anyway
            self._thread.join(timeout=6.0)
        self._session.close()

    def __enter__(self) -> "StatusFeed":
        return self.start()

    def __exit__(self, *exc: Any) -> None:
        self.close()
