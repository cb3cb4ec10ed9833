"""The one time master: it advances every participant window by window.

Each window ``[t, t + quantum)``: hand each participant the messages the media
deliver to it in the window, let all of them run (in parallel when they are
separate processes: none sees another's output of the same window, so the order
they finish in cannot matter), route what they sent through the media, run the
CAN bus to the window end, then pace against the wall clock if asked.
Virtual time is an integer count of nanoseconds and nothing else orders events.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable, Iterable, Protocol

from network.media import Media
from network.scenario import check_keys, require_number, section
from network.window import Done, Grant

ROLES = ("plant", "psoc", "mbed", "netpc")
RUN_KEYS = ("seed", "quantum_ms", "duration_s")


def run_settings(scenario: dict) -> dict:
    """The scenario's [run] table: seed and window length."""
    table = section(scenario, "run")
    check_keys(table, RUN_KEYS, "run")
    return {
        "seed": require_number(table.get("seed", 1), "run.seed", integer=True),
        "quantum_ns": int(round(require_number(table.get("quantum_ms", 1), "run.quantum_ms",
                                               minimum=0.01, maximum=100) * 1_000_000)),
    }


class Transport(Protocol):
    def exchange(self, grants: dict[str, Grant]) -> dict[str, Done]: ...


class ParticipantFailed(RuntimeError):
    def __init__(self, role: str, reason: str) -> None:
        super().__init__(f"{role}: {reason}")
        self.role = role
        self.reason = reason


class Pacer:
    """Keeps virtual time on the wall clock at ``speed`` (None: as fast as possible)."""

    def __init__(self, speed: float | None) -> None:
        self.speed = speed
        self._wall_start = time.monotonic()
        self._virtual_start_ns = 0
        self.lag_s = 0.0
        self.max_lag_s = 0.0

    def restart(self, t_ns: int) -> None:
        self._wall_start = time.monotonic()
        self._virtual_start_ns = t_ns

    def wait_until(self, t_ns: int) -> None:
        if self.speed is None:
            return
        target = self._wall_start + (t_ns - self._virtual_start_ns) / 1e9 / self.speed
        ahead = target - time.monotonic()
        if ahead > 0:
            time.sleep(ahead)
            self.lag_s = 0.0
        else:
            self.lag_s = -ahead
            self.max_lag_s = max(self.max_lag_s, self.lag_s)

    def real_time_factor(self, t_ns: int) -> float:
        wall = time.monotonic() - self._wall_start
        return (t_ns - self._virtual_start_ns) / 1e9 / wall if wall > 0 else 0.0


@dataclass
class ConductorConfig:
    quantum_ns: int = 1_000_000
    end_ns: int | None = None


class Conductor:
    def __init__(self, transport: Transport, media: Media, config: ConductorConfig,
                 pacer: Pacer, roles: Iterable[str] = ROLES) -> None:
        self.transport = transport
        self.media = media
        self.config = config
        self.pacer = pacer
        self.roles = tuple(roles)
        self.t_ns = 0
        self.seq = 0
        self.before_window: list[Callable[[int], None]] = []

    def step(self) -> None:
        t0 = self.t_ns
        t1 = t0 + self.config.quantum_ns
        for hook in self.before_window:
            hook(t0)
        boxes = self.media.inboxes(t0, t1)
        grants = {role: Grant(self.seq, t0, t1, boxes.get(role, [])) for role in self.roles}
        dones = self.transport.exchange(grants)
        for role in self.roles:          # fixed order: the media see one sequence
            done = dones[role]
            if done.error:
                raise ParticipantFailed(role, done.error)
            self.media.route(role, done.outbox)
        self.media.advance(t1)
        self.t_ns = t1
        self.seq += 1
        self.pacer.wait_until(t1)

    def finished(self) -> bool:
        return self.config.end_ns is not None and self.t_ns >= self.config.end_ns

    def run(self, should_stop: Callable[[], bool] = lambda: False) -> str:
        """Run until the end time or until ``should_stop()``; returns why it stopped."""
        self.pacer.restart(self.t_ns)
        while not self.finished():
            if should_stop():
                return "stopped"
            self.step()
        return "duration"

    def stop_participants(self) -> None:
        grants = {role: Grant(self.seq, self.t_ns, self.t_ns, [], stop=True) for role in self.roles}
        self.transport.exchange(grants)
