"""The per-task metrics of :func:`nodes.rtos.analysis.analyse`, folded over a trace one
record at a time: what a run's summary needs without holding the trace or its jobs.

Every number is the one ``analyse(header, events).to_json()`` gives (the same
definitions, the same integer sums, so the same floats): a job is kept only while it
is open, and a task keeps counts, sums and extremes of its closed jobs.
``tests/test_rtos_trace_summary.py`` holds the two to equality on generated traces.
"""

from __future__ import annotations

from collections import deque
from typing import Any, Iterable

from nodes.rtos.analysis import is_idle_task
from nodes.rtos.trace import TraceEvent

NAMING_KINDS = frozenset({"task_create", "task_state", "release", "job_end"})   # as analysis.task_names
COUNTED = NAMING_KINDS | {"isr_enter", "isr_exit", "release_lost", "stack"}    # every kind analyse() reads
OWNER_KINDS = frozenset({"task_state", "isr_enter", "isr_exit"})               # who has the CPU changes


class _Job:
    __slots__ = ("release_ns", "start_ns")

    def __init__(self, release_ns: int) -> None:
        self.release_ns = release_ns
        self.start_ns: int | None = None


class _Task:
    """One task's closed jobs as aggregates, its open ones as a queue."""

    def __init__(self) -> None:
        self.open: deque[_Job] = deque()
        self.state: str | None = None
        self.releases = self.lost = self.preemptions = self.misses = self.cpu_ns = self.stack_used = 0
        self.responses = self.response_sum = 0
        self.response_min: int | None = None
        self.response_max: int | None = None
        self.latency_min: int | None = None
        self.latency_max: int | None = None

    def start_head(self, t_ns: int) -> None:
        if self.open and self.open[0].start_ns is None and self.state == "running":
            self.open[0].start_ns = t_ns

    def close_job(self, t_ns: int, deadline_ns: int | None) -> None:
        job = self.open.popleft()
        response = t_ns - job.release_ns
        self.responses += 1
        self.response_sum += response
        self.response_min = response if self.response_min is None else min(self.response_min, response)
        self.response_max = response if self.response_max is None else max(self.response_max, response)
        if job.start_ns is not None:
            latency = job.start_ns - job.release_ns
            self.latency_min = latency if self.latency_min is None else min(self.latency_min, latency)
            self.latency_max = latency if self.latency_max is None else max(self.latency_max, latency)
        if deadline_ns is not None and response > deadline_ns:
            self.misses += 1


class TraceSummary:
    """``feed`` each record in time order, then ``to_json()``: ``analyse(...).to_json()``."""

    def __init__(self, header: dict[str, Any]) -> None:
        self.spec = header.get("tasks", {})
        run = header.get("run", {})
        self.end_ns = run["end_ns"] if isinstance(run, dict) and isinstance(run.get("end_ns"), int) else None
        self.names = list(self.spec)
        self._named = set(self.names)
        self.tasks: dict[str, _Task] = {}
        self.isr_ns: dict[str, int] = {}
        self.idle_ns = 0
        self.last_ns = 0
        self._running: str | None = None
        self._isrs: list[str] = []
        self._since = 0

    def _task(self, name: str) -> _Task:
        task = self.tasks.get(name)
        if task is None:
            task = self.tasks[name] = _Task()
        return task

    def _deadline(self, name: str) -> int | None:
        return self.spec.get(name, {}).get("deadline_ns")

    def _close(self, t_ns: int) -> None:
        """The CPU's owner since the last change had it until ``t_ns``."""
        if t_ns > self._since:
            duration = t_ns - self._since
            if self._isrs:
                owner = self._isrs[-1]
                self.isr_ns[owner] = self.isr_ns.get(owner, 0) + duration
            elif self._running is None or is_idle_task(self._running):
                self.idle_ns += duration
            else:
                self._task(self._running).cpu_ns += duration
        self._since = max(self._since, t_ns)

    def feed(self, ev: TraceEvent) -> None:
        self.feed_all((ev,))

    def feed_all(self, events: Iterable[TraceEvent | list]) -> "TraceSummary":
        """:meth:`feed` of each record in turn (a TraceEvent or the trace file's own
        ``[t_ns, kind, name(, arg)]`` list): the same state, in one loop with the CPU's
        owner in local names (a trace has a record every few microseconds)."""
        named, names, tasks, isr_ns, end_ns = self._named, self.names, self.tasks, self.isr_ns, self.end_ns
        since, running, isrs, idle_ns = self._since, self._running, self._isrs, self.idle_ns
        last_ns = self.last_ns
        try:
            for ev in events:
                last_ns, kind = ev[0], ev[1]
                if kind not in COUNTED:
                    continue
                name = ev[2]
                arg = ev[3] if len(ev) > 3 else None
                if kind in NAMING_KINDS and name not in named:
                    named.add(name)
                    names.append(name)
                if kind == "task_create":
                    continue
                if kind in OWNER_KINDS:
                    now = last_ns if end_ns is None or last_ns < end_ns else end_ns
                    if now > since:           # the owner since the last change had the CPU until now
                        if isrs:
                            isr_ns[isrs[-1]] = isr_ns.get(isrs[-1], 0) + now - since
                        elif running is None or is_idle_task(running):
                            idle_ns += now - since
                        else:
                            (tasks.get(running) or self._task(running)).cpu_ns += now - since
                        since = now
                    if kind == "isr_enter":
                        isrs.append(name)
                        isr_ns.setdefault(name, 0)
                        continue
                    if kind == "isr_exit":
                        if isrs and isrs[-1] == name:       # the innermost, as nearly always
                            isrs.pop()
                        elif name in isrs:
                            del isrs[len(isrs) - 1 - isrs[::-1].index(name)]
                        continue
                    if arg == "running":
                        running = name
                    elif running == name:
                        running = None
                task = tasks.get(name) or self._task(name)
                if kind == "task_state":
                    if task.state == "running" and arg == "ready" and task.open and task.open[0].start_ns is not None:
                        task.preemptions += 1
                    task.state = arg
                    task.start_head(last_ns)
                elif kind == "release":
                    task.releases += 1
                    task.open.append(_Job(last_ns))
                    task.start_head(last_ns)
                elif kind == "job_end":
                    if task.open:
                        task.close_job(last_ns, self._deadline(name))
                    task.start_head(last_ns)
                elif kind == "release_lost":
                    task.lost += 1
                elif kind == "stack":
                    task.stack_used = max(task.stack_used, arg)
        finally:
            self._since, self._running, self.idle_ns, self.last_ns = since, running, idle_ns, last_ns
        return self

    def to_json(self) -> dict[str, Any]:
        end = self.last_ns if self.end_ns is None else self.end_ns
        self._close(end)
        names = [n for n in self.names if not is_idle_task(n)]
        tasks = {name: self._task_json(name, self.tasks.get(name) or _Task(), end) for name in names}
        return {"duration_us": end / 1000.0,
                "utilisation": (end - self.idle_ns) / end if end > 0 else 0.0,
                "idle_us": self.idle_ns / 1000.0,
                "isr_us": {name: ns / 1000.0 for name, ns in self.isr_ns.items()},
                "tasks": tasks}

    def _task_json(self, name: str, task: _Task, end_ns: int) -> dict[str, Any]:
        spec = self.spec.get(name, {})
        deadline = spec.get("deadline_ns")
        late_open = 0 if deadline is None else sum(end_ns - job.release_ns > deadline for job in task.open)
        stack_bytes = spec.get("stack_bytes")
        us = (lambda ns: None if ns is None else ns / 1000.0)
        return {
            "releases": task.releases,
            "response_us": {"min": us(task.response_min),
                            "mean": us(task.response_sum / task.responses) if task.responses else None,
                            "max": us(task.response_max)},
            "jitter_us": us(None if task.latency_min is None else task.latency_max - task.latency_min),
            "preemptions": task.preemptions,
            "deadline_misses": task.misses + late_open,
            "lost_releases": task.lost,
            "cpu_us": us(task.cpu_ns),
            "stack_bytes": stack_bytes,
            "stack_high_water_bytes": None if stack_bytes is None or not task.stack_used
            else stack_bytes - task.stack_used,
        }
