"""A Python node for the Ethernet MAC's tests: on an Ethernet link with a firmware node
(settings ``peer``, default ``echoer``), it sends a datagram every millisecond from 2 ms
on and keeps the answers, with their delivery instants, in ``answers`` and in
``<role>_answers.log`` of the run."""

from __future__ import annotations

from network.participant import Participant, run_file
from network.window import ETH, NEVER_NS, Envelope, Step

PERIOD_NS = 1_000_000


class Pinger(Participant):
    def __init__(self, scenario, run_dir) -> None:
        settings = scenario.get("node", {})
        self.peer = settings.get("peer", "echoer")
        self.next_ns = 2 * PERIOD_NS
        self.last_ns = settings.get("last_ms", 1_000_000) * 1_000_000
        self.answers: list[tuple[int, bytes]] = []
        self.run_dir = run_dir
        self._log = None

    def _next(self) -> int:
        return self.next_ns if self.next_ns <= self.last_ns else NEVER_NS

    def advance(self, t_start_ns: int, t_end_ns: int, inbox: list[Envelope]) -> Step:
        for env in inbox:
            if env.kind == ETH:
                self.answers.append((env.t_ns, env.payload[2]))
                self._record(env.t_ns, env.payload[2])
        t = self._next()
        if t < t_end_ns:
            self.next_ns += PERIOD_NS
            data = f"ping {t // PERIOD_NS}".encode()
            return Step([Envelope(t, ETH, [self.role, self.peer, data])], t + 1, self._next())
        return Step([], t_end_ns, self._next())

    def _record(self, t_ns: int, data: bytes) -> None:
        if self.run_dir is None:
            return
        if self._log is None:
            self._log = open(run_file(self.run_dir, f"{self.role}_answers.log"), "w")
        self._log.write(f"{t_ns} {data.hex()}\n")
        self._log.flush()

    def status(self) -> dict:
        return {"answers": len(self.answers), "summary": f"{len(self.answers)} answers"}

    def close(self) -> None:
        if self._log is not None:
            self._log.close()
