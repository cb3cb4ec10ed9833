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
``queue_lock``      semaphore/queue      task whose blocking call locked it (queue_lock cost)
``queue_unlock``    semaphore/queue      [sends, receives] ISRs made while it was locked
``sb_send``         stream/message buf   bytes written (a message's length prefix not counted)
``sb_receive``      stream/message buf   bytes read
``sb_wait``         stream/message buf   task that blocks in a send or receive
``sb_wake``         stream/message buf   task a send or receive notified
``sb_timeout``      stream/message buf   task whose wait ended without that notification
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
from typing import Any, Iterable, Iterator, NamedTuple

import msgpack

from network.participant import RecordFile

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
        self._file = RecordFile(Path(path), "wb")
        self._out = self._file.file
        self._out.write(self._packer.pack({"format": TRACE_FORMAT, **header}))

    def write(self, events: list[TraceEvent]) -> None:
        pack = self._packer.pack
        self._out.write(b"".join(pack(tuple(ev)) for ev in events))
        if events:
            self._file.written(events[-1].t_ns)

    def close(self) -> None:
        self._out.close()


def write_trace(path: str | Path, header: dict[str, Any], events: Iterable[TraceEvent]) -> None:
    """Write a whole trace at once (see :class:`TraceWriter`)."""
    writer = TraceWriter(path, header)
    try:
        writer.write(list(events))
    finally:
        writer.close()


def read_trace(path: str | Path) -> tuple[dict[str, Any], list[TraceEvent]]:
    """The header and records of a trace file; a truncated tail is left out silently
    (use :func:`scan_trace` to hear about it). Raises ValueError if it is not a trace."""
    header, events, _tail = scan_trace(path)
    return header, events


def scan_trace(path: str | Path) -> tuple[dict[str, Any], list[TraceEvent], str | None]:
    """Header, records and a note on a truncated tail (None if the file ends cleanly).

    A trace cut by a crash mid-record keeps every whole record before the cut; a record
    that is not ``[t_ns, kind, name, arg]`` with a non-negative integer time, or one
    earlier than its predecessor, makes the file unreadable (ValueError saying which).
    """
    with open(path, "rb") as src:
        size = src.seek(0, 2)
        src.seek(0)
        unpacker = msgpack.Unpacker(src, raw=False, strict_map_key=False)
        header = _header(unpacker, size)
        events: list[TraceEvent] = []
        good_end = unpacker.tell()
        for ev in _records(unpacker):
            events.append(ev)
            good_end = unpacker.tell()
    tail = None
    if good_end < size:
        last = f", the last at {events[-1].t_ns / 1e6:.3f} ms" if events else ""
        tail = f"truncated: {size - good_end} trailing bytes ignored after {len(events)} whole records{last}"
    return header, events, tail


def iter_trace(path: str | Path) -> tuple[dict[str, Any], Iterator[TraceEvent]]:
    """The header and the records one at a time, the file read a block at a time (what
    :func:`read_trace` gives, without holding the records: a trace of any length)."""
    src, unpacker, header = _open(path)

    def records() -> Iterator[TraceEvent]:
        with src:
            yield from _records(unpacker)
    return header, records()


def _open(path: str | Path) -> tuple[Any, msgpack.Unpacker, dict[str, Any]]:
    """The open file, its unpacker past the header, and the header."""
    src = open(path, "rb")
    try:
        size = src.seek(0, 2)
        src.seek(0)
        unpacker = msgpack.Unpacker(src, raw=False, strict_map_key=False)
        return src, unpacker, _header(unpacker, size)
    except BaseException:
        src.close()
        raise


def iter_trace_blocks(path: str | Path, records: int = 4096) -> tuple[dict[str, Any], Iterator[list]]:
    """The header and the records in lists of up to ``records``, each record the file's
    own ``[t_ns, kind, name(, arg)]`` list, checked as :func:`iter_trace` checks it (a
    record that is not plain becomes its TraceEvent): for a fold that reads every record
    of a long trace, without a TraceEvent and a generator step for each."""
    src, unpacker, header = _open(path)
    return header, _blocks(src, unpacker, records)


def _blocks(src, unpacker: msgpack.Unpacker, size: int) -> Iterator[list]:
    previous, block = 0, []
    with src:
        try:
            for index, rec in enumerate(unpacker):
                # the check of _records, in line
                if type(rec) is list and 3 <= len(rec) <= 4 and type(rec[0]) is int and rec[0] >= previous \
                        and type(rec[1]) is str and type(rec[2]) is str:
                    previous = rec[0]
                else:
                    rec = _checked_event(index, rec, previous)
                    previous = rec.t_ns
                block.append(rec)
                if len(block) == size:
                    yield block
                    block = []
        except (msgpack.UnpackException, TypeError) as err:     # TypeError: an unhashable map key
            raise ValueError(f"not msgpack ({type(err).__name__})") from None
    if block:
        yield block


def _header(unpacker: msgpack.Unpacker, size: int) -> dict[str, Any]:
    try:
        header = next(unpacker, None)
    except (msgpack.UnpackException, TypeError) as err:     # TypeError: an unhashable map key
        raise ValueError(f"not msgpack ({type(err).__name__})") from None
    if header is None:
        raise ValueError("empty file, not an AxeBot RTOS trace" if size == 0 else "truncated inside its header")
    if not isinstance(header, dict) or header.get("format") != TRACE_FORMAT:
        raise ValueError(f"not an AxeBot RTOS trace ({TRACE_FORMAT})")
    return header


def _records(unpacker: msgpack.Unpacker) -> Iterator[TraceEvent]:
    """Each whole record, checked; a truncated tail ends them."""
    previous = 0
    try:
        for index, rec in enumerate(unpacker):
            # the common record checked in one expression; any other by _checked_event, which says what is wrong
            if type(rec) is list and 3 <= len(rec) <= 4 and type(rec[0]) is int and rec[0] >= previous \
                    and type(rec[1]) is str and type(rec[2]) is str:
                ev = TraceEvent(*rec)
            else:
                ev = _checked_event(index, rec, previous)
            previous = ev.t_ns
            yield ev
    except (msgpack.UnpackException, TypeError) as err:     # TypeError: an unhashable map key
        raise ValueError(f"not msgpack ({type(err).__name__})") from None


def _checked_event(index: int, rec: Any, previous_t_ns: int) -> TraceEvent:
    if not isinstance(rec, (list, tuple)) or not 3 <= len(rec) <= 4:
        raise ValueError(f"record {index}: expected [t_ns, kind, name, arg], got {type(rec).__name__}")
    t_ns, kind, name = rec[0], rec[1], rec[2]
    if isinstance(t_ns, bool) or not isinstance(t_ns, int) or t_ns < 0:
        raise ValueError(f"record {index}: time must be a non-negative integer of ns, got {type(t_ns).__name__}")
    if not isinstance(kind, str) or not isinstance(name, str):
        raise ValueError(f"record {index}: kind and name must be strings")
    if t_ns < previous_t_ns:
        raise ValueError(f"record {index} at {t_ns} ns is earlier than the record before it "
                         f"({previous_t_ns} ns): records must be in time order")
    return TraceEvent(*rec)
