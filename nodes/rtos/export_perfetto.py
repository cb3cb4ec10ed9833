"""Chrome Trace Event JSON of a kernel trace (opens in ui.perfetto.dev).

Format: ``{"traceEvents": [...], "displayTimeUnit": "ns"}`` with ``ts``/``dur``
in µs (floats, so 1 ns survives; reference ``rtos.md`` §4.2). One thread (tid)
per task and per ISR, named by ``M`` metadata records and sorted ISRs first,
then tasks by priority. Execution is drawn as ``X`` slices — exactly the
intervals of :func:`nodes.rtos.analysis.execution_intervals`, which never
overlap on one tid (the Perfetto nesting rule). Releases, lost releases, job
ends and deadline misses are thread-scoped instants (``ph = "i"``, ``s = "t"``);
pins are counters (``ph = "C"``).

A pure function of ``(header, events)``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from nodes.rtos.analysis import analyse, execution_intervals, isr_names, task_names, trace_end_ns
from nodes.rtos.trace import TraceEvent

PID = 1
INSTANT_KINDS = {"release": "release", "release_lost": "release lost", "job_end": "job end"}


def _us(ns: int) -> float:
    return ns / 1000.0


def thread_ids(header: dict[str, Any], events: list[TraceEvent]) -> dict[str, int]:
    """ISRs get tids 1.., then tasks from highest to lowest priority."""
    spec = header.get("tasks", {})
    tasks = sorted(task_names(header, events),
                   key=lambda n: -(spec.get(n, {}).get("priority") or 0))
    return {name: tid for tid, name in enumerate(isr_names(events) + tasks, start=1)}


def chrome_trace(header: dict[str, Any], events: list[TraceEvent],
                 window_ns: tuple[int, int] | None = None) -> dict[str, Any]:
    """The Chrome-JSON document; ``window_ns`` keeps only ``[start, end)``."""
    end = trace_end_ns(header, events)
    lo, hi = window_ns if window_ns else (0, end)
    tids = thread_ids(header, events)
    isrs = set(isr_names(events))
    out: list[dict[str, Any]] = [
        {"ph": "M", "pid": PID, "tid": 0, "name": "process_name", "args": {"name": "psoc"}},
    ]
    for name, tid in tids.items():
        out.append({"ph": "M", "pid": PID, "tid": tid, "name": "thread_name", "args": {"name": name}})
        out.append({"ph": "M", "pid": PID, "tid": tid, "name": "thread_sort_index", "args": {"sort_index": tid}})
    for name, intervals in execution_intervals(header, events, end).items():
        cat = "isr" if name in isrs else "task"
        for start, stop in intervals:
            start, stop = max(start, lo), min(stop, hi)
            if stop > start:
                out.append({"ph": "X", "pid": PID, "tid": tids[name], "name": name, "cat": cat,
                            "ts": _us(start), "dur": _us(stop - start)})
    out += _instants(header, events, tids, lo, hi)
    out += _pin_counters(events, lo, hi)
    return {"traceEvents": out, "displayTimeUnit": "ns",
            "otherData": {"kernel": header.get("kernel", {})}}


def _instants(header: dict[str, Any], events: list[TraceEvent], tids: dict[str, int],
              lo: int, hi: int) -> list[dict[str, Any]]:
    out = []
    for ev in events:
        if ev.kind in INSTANT_KINDS and ev.name in tids and lo <= ev.t_ns < hi:
            out.append(_instant(INSTANT_KINDS[ev.kind], ev.t_ns, tids[ev.name]))
    for name, tm in analyse(header, events).tasks.items():
        if tm.deadline_ns is None:
            continue
        for job in tm.jobs:
            due = job.release_ns + tm.deadline_ns
            if (job.end_ns is None or job.end_ns > due) and lo <= due < hi:
                out.append(_instant("deadline miss", due, tids[name]))
    return out


def _instant(label: str, t_ns: int, tid: int) -> dict[str, Any]:
    return {"ph": "i", "s": "t", "pid": PID, "tid": tid, "name": label, "cat": "job", "ts": _us(t_ns)}


def _pin_counters(events: list[TraceEvent], lo: int, hi: int) -> list[dict[str, Any]]:
    return [{"ph": "C", "pid": PID, "name": ev.name, "ts": _us(ev.t_ns), "args": {"value": ev.arg}}
            for ev in events if ev.kind == "pin" and lo <= ev.t_ns < hi]


def write_chrome_trace(path: str | Path, header: dict[str, Any], events: list[TraceEvent],
                       window_ns: tuple[int, int] | None = None) -> None:
    Path(path).write_text(json.dumps(chrome_trace(header, events, window_ns)))
