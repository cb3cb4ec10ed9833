"""The kernel's event trace: one record per thing that happened, integer ns.

Every exporter (Perfetto JSON, VCD, Gantt PNG) and every metric (response time,
jitter, preemptions, lost releases) is a pure function of this list, so the
live counters and the offline analysis of a saved run cannot disagree.

Record kinds (``kind``; ``name`` is the subject, ``arg`` depends on the kind):

==================  ===================  ==============================================
kind                name                 arg
==================  ===================  ==============================================
``task_create``     task                 priority (int)
``task_state``      task                 new state: "running", "ready", "blocked",
                                         "suspended", "deleted" (traceTASK_SWITCHED_IN/OUT,
                                         traceMOVED_TASK_TO_READY_STATE, ...; "deleted"
                                         when a body returns: traceTASK_DELETE)
``priority``        task                 new effective priority (mutex inheritance)
``release``         task                 None: a job of the task was released
``release_lost``    task                 None: a release was lost (semaphore full)
``job_end``         task                 None: the oldest unfinished job has completed (FIFO)
``isr_enter``       isr                  None (traceISR_ENTER); "SysTick" when the
                                         tick handler has a cost (tick_isr_ns > 0)
``isr_exit``        isr                  None (traceISR_EXIT)
``tick``            "tick"               tick count after the increment
``stack``           task                 deepest stack use so far in bytes (a compute's
                                         declared stack_bytes beyond the previous maximum)
``tick_pended``     "tick"               xPendedTicks: a tick while the scheduler is suspended
``sched_suspend``   task                 nesting depth after vTaskSuspendAll
``sched_resume``    task                 nesting depth after xTaskResumeAll
``timer_command``   software timer       "start", "reset", "stop", "change_period" (received)
``timer_expired``   software timer       how many times its callback has been called
``eg_set``          event group          bits after the set (before waiters' clear-on-exit)
``eg_clear``        event group          bits after the clear
``eg_wait``         event group          task that blocks in xEventGroupWaitBits
``eg_wake``         event group          task a set unblocked
``eg_timeout``      event group          task whose wait timed out
``sem_give``        semaphore/queue      giver (task or isr name)
``sem_give_failed`` semaphore/queue      giver (queue full: traceQUEUE_SEND_FROM_ISR_FAILED)
``sem_take``        semaphore/queue      taker
``sem_timeout``     semaphore/queue      task whose take/receive timed out
``mutex_lock``      mutex                task
``mutex_unlock``    mutex                task
``pin``             pin (e.g. "psoc.gp2d02_vin")  new level or value (int)
``mark``            free label           free value (firmware annotations); the
                                         kernel writes "stack_overflow" (arg: task)
                                         at switch-out (configCHECK_FOR_STACK_OVERFLOW)
==================  ===================  ==============================================

Records are ordered by time, then by the order the kernel produced them.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterable, NamedTuple

import msgpack

TRACE_FORMAT = "axebot-rtos-trace/1"


class TraceEvent(NamedTuple):
    t_ns: int
    kind: str
    name: str
    arg: Any = None


class TraceWriter:
    """The trace file, written as the run goes: a header, then records in batches.

    A long run keeps no trace in memory and a stop at any window boundary leaves a
    complete, readable file. ``header`` describes the task set so a saved trace can
    be analysed alone: ``{"kernel": {...config...}, "tasks": {name: {"priority",
    "period_ns", "deadline_ns", "wcet_ns", ...}}}``.
    """

    def __init__(self, path: str | Path, header: dict[str, Any]) -> None:
        self._packer = msgpack.Packer()
        self._out = open(path, "wb")
        self._out.write(self._packer.pack({"format": TRACE_FORMAT, **header}))

    def write(self, events: Iterable[TraceEvent]) -> None:
        pack = self._packer.pack
        self._out.write(b"".join(pack(tuple(ev)) for ev in events))

    def close(self) -> None:
        self._out.close()


def write_trace(path: str | Path, header: dict[str, Any], events: Iterable[TraceEvent]) -> None:
    """Write a whole trace at once (see :class:`TraceWriter`)."""
    writer = TraceWriter(path, header)
    try:
        writer.write(events)
    finally:
        writer.close()


def read_trace(path: str | Path) -> tuple[dict[str, Any], list[TraceEvent]]:
    with open(path, "rb") as src:
        unpacker = msgpack.Unpacker(src, raw=False, strict_map_key=False)
        header = next(unpacker)
        if not isinstance(header, dict) or header.get("format") != TRACE_FORMAT:
            raise ValueError(f"{path}: not an AxeBot RTOS trace ({TRACE_FORMAT})")
        return header, [TraceEvent(*rec) for rec in unpacker]
