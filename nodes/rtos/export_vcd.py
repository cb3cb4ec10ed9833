"""VCD (IEEE 1364-2005 §18) of a kernel trace, for GTKWave or Surfer, via pyvcd.

Timescale 1 ns, so every trace timestamp is exact. Variables (reference
``rtos.md`` §4.1):

- ``tasks.<task>.state``: string (GTKWave extension) running/ready/blocked/suspended;
- ``tasks.<task>.state_code``: the same state as a 3-bit integer, for readers that keep
  to IEEE 1364 and skip string variables: FreeRTOS's ``eTaskState`` numbering
  (:data:`STATE_CODES`: 0 running, 1 ready, 2 blocked, 3 suspended, 4 deleted), 5
  (``eInvalid``) before the task's first state;
- ``tasks.<task>.running``: wire, 1 while the task actually executes (an ISR on
  top of it clears it; the intervals of :func:`analysis.execution_intervals`, and
  for the idle task of :func:`analysis.idle_intervals`);
- ``isrs.<isr>.active``: wire, 1 between ``isr_enter`` and ``isr_exit``;
- ``pins.<prefix>.<pin>``: one variable per ``pin`` record name (``psoc.gp2d02_vin``
  becomes scope ``pins.psoc``, var ``gp2d02_vin``): a wire when every value is 0/1,
  else a 32-bit integer.

Several changes of one variable at one timestamp keep the last value, so a
viewer never sees a zero-width glitch. A pure function of ``(header, events)``.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any, TextIO

from vcd import VCDWriter

from nodes.rtos.analysis import (execution_intervals, idle_intervals, isr_names, state_intervals,
                                 task_names, trace_end_ns)
from nodes.rtos.trace import TraceEvent


# eTaskState of FreeRTOS's task.h (what eTaskGetState returns), eInvalid before any state
STATE_CODES = {"running": 0, "ready": 1, "blocked": 2, "suspended": 3, "deleted": 4}
NO_STATE_CODE = 5


def _ident(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_]", "_", name) or "_"


def _pin_scope(name: str) -> tuple[str, str]:
    prefix, _, leaf = name.rpartition(".")
    return ("pins." + ".".join(_ident(p) for p in prefix.split("."))) if prefix else "pins", _ident(leaf)


def write_vcd_stream(out: TextIO, header: dict[str, Any], events: list[TraceEvent]) -> None:
    end = trace_end_ns(header, events)
    changes: list[tuple[int, int, Any]] = []  # (t_ns, var index, value)
    variables: list[tuple[str, str, str, int | None, Any]] = []  # scope, name, type, size, init

    def declare(scope: str, name: str, var_type: str, size: int | None, init: Any) -> int:
        variables.append((scope, name, var_type, size, init))
        return len(variables) - 1

    executed = {**execution_intervals(header, events, end), **idle_intervals(events, end)}
    for task in task_names(header, events):
        state_var = declare(f"tasks.{_ident(task)}", "state", "string", None, "")
        code_var = declare(f"tasks.{_ident(task)}", "state_code", "integer", 3, NO_STATE_CODE)
        for start, _stop, state in state_intervals(header, events, end).get(task, []):
            changes.append((start, state_var, state))
            changes.append((start, code_var, STATE_CODES[state]))
        _add_pulses(changes, declare(f"tasks.{_ident(task)}", "running", "wire", 1, 0), executed.get(task, []))
    for isr in isr_names(events):
        _add_pulses(changes, declare(f"isrs.{_ident(isr)}", "active", "wire", 1, 0), _isr_active(events, isr, end))
    pin_vars: dict[str, int] = {}
    for ev in events:
        if ev.kind == "pin" and ev.name not in pin_vars:
            binary = all(e.arg in (0, 1) for e in events if e.kind == "pin" and e.name == ev.name)
            scope, leaf = _pin_scope(ev.name)
            pin_vars[ev.name] = declare(scope, leaf, "wire" if binary else "integer", 1 if binary else 32, 0)
        if ev.kind == "pin":
            changes.append((ev.t_ns, pin_vars[ev.name], int(ev.arg)))

    with VCDWriter(out, timescale="1 ns", date="axebot", version="axebot rtos trace") as writer:
        handles = [writer.register_var(s, n, t, size=z, init=i) for s, n, t, z, i in variables]
        last: list[Any] = [v[4] for v in variables]
        for t_ns, var, value in _last_per_instant(changes):
            if value != last[var]:
                writer.change(handles[var], t_ns, value)
                last[var] = value
        writer.flush(end)


def _add_pulses(changes: list[tuple[int, int, Any]], var: int, intervals: list[tuple[int, int]]) -> None:
    for start, stop in intervals:
        changes.append((start, var, 1))
        changes.append((stop, var, 0))


def _isr_active(events: list[TraceEvent], isr: str, end: int) -> list[tuple[int, int]]:
    out, depth, since = [], 0, 0
    for ev in events:
        if ev.name != isr or ev.kind not in ("isr_enter", "isr_exit"):
            continue
        if ev.kind == "isr_enter":
            depth, since = depth + 1, (ev.t_ns if depth == 0 else since)
        elif depth:
            depth -= 1
            if depth == 0:
                out.append((since, ev.t_ns))
    if depth:
        out.append((since, end))
    return out


def _last_per_instant(changes: list[tuple[int, int, Any]]) -> list[tuple[int, int, Any]]:
    """Sorted by time (stable); of several changes of one var at one t, the last."""
    ordered = sorted(enumerate(changes), key=lambda ic: (ic[1][0], ic[0]))
    final: dict[tuple[int, int], tuple[int, Any]] = {}
    for order, (t_ns, var, value) in ordered:
        final[(t_ns, var)] = (order, value)
    return sorted(((t, var, value) for (t, var), (_o, value) in final.items()),
                  key=lambda c: (c[0], c[1]))


def write_vcd(path: str | Path, header: dict[str, Any], events: list[TraceEvent]) -> None:
    with open(path, "w") as out:
        write_vcd_stream(out, header, events)


# GTKWave's zoom z: 200 pixels of the wave pane show 2**-z timescale units (calczoom in
# its wavewindow.c, zoombase 2). -26 is 2**26 ns = 67 ms per 200 pixels, about 130 ms in
# a 400-pixel pane: more than one T_C cycle of the kinematic task
GTKW_ZOOM = -26.0


def write_gtkw_stream(out: TextIO, header: dict[str, Any], events: list[TraceEvent]) -> None:
    """A GTKWave save file for the VCD of ``(header, events)``: every variable under its
    full name, one group per task, closed (running above state and state_code, tasks in
    priority order as the header lists them, idle last), then the ISRs and the pins.

    No ``[dumpfile]``: the file opens any run's trace (``gtkwave psoc_trace.vcd
    psoc_trace.gtkw``), and a pure function keeps it byte-identical for one task set.
    """
    from vcd.gtkw import GTKWSave

    save = GTKWSave(out)
    save.comment("AxeBot PSoC kernel trace: gtkwave psoc_trace.vcd psoc_trace.gtkw")
    save.zoom_markers(GTKW_ZOOM)
    save.signals_width(300)
    save.treeopen("tasks")
    with save.group("tasks"):
        for task in task_names(header, events):
            with save.group(task, closed=True):
                save.trace(f"tasks.{_ident(task)}.running", datafmt="bin")
                save.trace(f"tasks.{_ident(task)}.state", datafmt="ascii")
                save.trace(f"tasks.{_ident(task)}.state_code", datafmt="dec")
    isrs = isr_names(events)
    if isrs:
        with save.group("isrs"):
            for isr in isrs:
                save.trace(f"isrs.{_ident(isr)}.active", datafmt="bin")
    # decimal for every pin: GTKWave draws a 1-bit wire as a waveform whatever the format,
    # and the file then does not depend on whether a run happened to drive a PWM
    pins = list(dict.fromkeys(ev.name for ev in events if ev.kind == "pin"))
    if pins:
        with save.group("pins"):
            for name in pins:
                scope, leaf = _pin_scope(name)
                save.trace(f"{scope}.{leaf}", datafmt="dec")


def write_gtkw(path: str | Path, header: dict[str, Any], events: list[TraceEvent]) -> None:
    with open(path, "w") as out:
        write_gtkw_stream(out, header, events)
