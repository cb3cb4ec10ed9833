"""The one-pass trace summary of a run's report gives ``analyse(header, events).to_json()``
exactly: on a real firmware trace and on generated ones (releases that queue, jobs
that end or stay open past their deadline, nested ISRs, idle, tasks the header does
not name, a header end before the last record)."""

from __future__ import annotations

from hypothesis import given, settings, strategies as st

from axebot.inline import InlineRun
from network import scenario as scenarios
from nodes.psoc import TRACE_FILE
from nodes.rtos.analysis import analyse
from nodes.rtos.trace import TraceEvent, iter_trace, read_trace
from nodes.rtos.trace_summary import TraceSummary

TASKS = ("a", "b", "IDLE", "extra")
ISRS = ("tick", "uart")


def test_a_firmware_trace_summarises_as_the_analysis(tmp_path):
    InlineRun(scenarios.load("point"), tmp_path / "run", 1.0).run()
    header, events = read_trace(tmp_path / "run" / TRACE_FILE)
    streamed_header, stream = iter_trace(tmp_path / "run" / TRACE_FILE)
    assert streamed_header == header
    assert TraceSummary(header).feed_all(stream).to_json() == analyse(header, events).to_json()


record = st.one_of(
    st.tuples(st.sampled_from(("release", "job_end", "release_lost", "task_create")), st.sampled_from(TASKS),
              st.none()),
    st.tuples(st.just("task_state"), st.sampled_from(TASKS), st.sampled_from(("running", "ready", "blocked"))),
    st.tuples(st.sampled_from(("isr_enter", "isr_exit")), st.sampled_from(ISRS), st.none()),
    st.tuples(st.just("stack"), st.sampled_from(TASKS), st.integers(0, 512)),
    st.tuples(st.sampled_from(("mark", "tick", "sem_give")), st.just("note"), st.none()))


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 5_000), record), max_size=80), st.one_of(st.none(), st.integers(0, 400_000)),
       st.booleans())
def test_generated_traces_summarise_as_the_analysis(steps, end_ns, named):
    t, events = 0, []
    for gap, (kind, name, arg) in steps:
        t += gap
        events.append(TraceEvent(t, kind, name, arg))
    header = {"format": "x", "tasks": {"a": {"priority": 2, "deadline_ns": 3_000, "stack_bytes": 256},
                                       "b": {"priority": 1, "deadline_ns": 9_000}} if named else {}}
    if end_ns is not None:
        header["run"] = {"end_ns": end_ns}
    expected = analyse(header, events).to_json()
    assert TraceSummary(header).feed_all(events).to_json() == expected
    # one record at a time, and the file's own lists (no arg: three items), in blocks
    one_by_one = TraceSummary(header)
    for ev in events:
        one_by_one.feed(ev)
    assert one_by_one.to_json() == expected
    raw = [list(ev) if ev.arg is not None else list(ev[:3]) for ev in events]
    in_blocks = TraceSummary(header)
    for k in range(0, len(raw), 7):
        in_blocks.feed_all(raw[k:k + 7])
    assert in_blocks.to_json() == expected
