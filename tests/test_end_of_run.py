"""What follows a run, made faster, held to what it made before: run.mcap written by a
forked child beside the summary is the file written in one process; the recording's
merge of its sources in windows is ``heapq.merge``; the kernel trace read a block at a
time is the trace read a record at a time, errors and all."""

from __future__ import annotations

import gc
import heapq
import json
import os
import shutil
import threading
from pathlib import Path

import msgpack
import pytest
from hypothesis import given, settings, strategies as st

from axebot.cli import main
from axebot.foxglove_stream import Message, OutOfOrder, merge_in_windows
from axebot.inline import InlineRun
from axebot.mcap_record import write_mcap
from axebot.recording_job import RecordingJob
from axebot.report import summarise
from network import runs, scenario as scenarios
from nodes.psoc import TRACE_FILE
from nodes.rtos.trace import iter_trace, iter_trace_blocks

DURATION_S = 1.5


@pytest.fixture(scope="module")
def ended_run(tmp_path_factory) -> Path:
    """A finished run without its recording, as ``axebot up --inline`` leaves it for the job."""
    path = tmp_path_factory.mktemp("eor") / "run"
    InlineRun(scenarios.load("point"), path, DURATION_S).run(recording=False)
    assert not (path / "run.mcap").exists()
    return path


def test_the_recording_written_beside_the_summary_is_the_one_written_alone(ended_run, tmp_path):
    run_dir = tmp_path / "run"
    shutil.copytree(ended_run, run_dir)
    job = RecordingJob(run_dir)
    # pytest runs the test in its one thread: the job is a child of its own
    assert (job._pid is not None) == (threading.active_count() == 1)
    summary = summarise(run_dir, plots_later=True, recording=job.start().wait)
    assert summary["recording"] == str(run_dir / "run.mcap")
    assert "recording" in summary["text"]
    alone = write_mcap(ended_run, tmp_path / "alone.mcap")
    assert (run_dir / "run.mcap").read_bytes() == alone.read_bytes()
    paths = ("run_dir", "plots", "recording", "text")
    assert {k: v for k, v in summary.items() if k not in paths} == \
        {k: v for k, v in summarise(ended_run, plots_later=True).items() if k not in paths}


def test_a_failing_child_leaves_its_error_to_the_parent_with_the_same_message(ended_run, tmp_path):
    run_dir = tmp_path / "run"
    shutil.copytree(ended_run, run_dir)
    (run_dir / TRACE_FILE).write_bytes(msgpack.packb({"format": "something else"}))
    with pytest.raises(ValueError) as alone:
        write_mcap(run_dir)
    with pytest.raises(ValueError) as beside:
        RecordingJob(run_dir).wait()
    assert str(beside.value) == str(alone.value)
    assert not (run_dir / "run.mcap").exists()


def test_a_job_cancelled_before_its_start_writes_nothing_and_leaves_no_child(ended_run, tmp_path):
    run_dir = tmp_path / "run"
    shutil.copytree(ended_run, run_dir)
    job = RecordingJob(run_dir)
    pid = job._pid
    job.cancel()
    job.wait()
    assert not (run_dir / "run.mcap").exists()
    if pid is not None:
        with pytest.raises(ChildProcessError):
            os.waitpid(pid, os.WNOHANG)


def test_a_process_with_other_threads_writes_the_recording_itself(ended_run, tmp_path):
    run_dir = tmp_path / "run"
    shutil.copytree(ended_run, run_dir)
    release = threading.Event()
    other = threading.Thread(target=release.wait, args=(60,))
    other.start()
    try:
        job = RecordingJob(run_dir)
        assert job._pid is None
        job.wait()
    finally:
        release.set()
        other.join()
    assert (run_dir / "run.mcap").read_bytes() == write_mcap(ended_run, tmp_path / "alone.mcap").read_bytes()


def test_axebot_up_inline_freezes_the_network_before_the_end_of_run_work(tmp_path, capsys):
    """The run's objects are left to the exit: no collection after the run walks them."""
    run_dir = tmp_path / "run"
    gc.unfreeze()
    try:
        assert main(["up", "--inline", "--scenario", "point", "--speed", "max", "--duration", "0.3",
                     "--run-dir", str(run_dir)]) == 0
        assert gc.get_freeze_count() > 0
    finally:
        gc.unfreeze()
        plotter = json.loads((run_dir / runs.RUN_FILE).read_text()).get("plot_pid")
        if plotter:
            os.waitpid(plotter, 0)      # the background `axebot plot`, a child of this process
    assert "recording" in capsys.readouterr().out
    assert (run_dir / "run.mcap").exists()


sorted_sources = st.lists(st.lists(st.integers(0, 40), max_size=30).map(sorted), max_size=6)


@settings(max_examples=300, deadline=None)
@given(sorted_sources, st.integers(1, 50))
def test_a_merge_in_windows_is_heapq_merge(times, window_ns):
    sources = [[Message(t, f"s{k}", bytes([i % 256])) for i, t in enumerate(ts)] for k, ts in enumerate(times)]
    merged = list(merge_in_windows(sources, window_ns))
    assert merged == list(heapq.merge(*sources, key=lambda m: m.t_ns))


def test_a_source_that_goes_back_in_time_is_out_of_order():
    sources = [[Message(1, "a", b""), Message(5, "a", b"")], [Message(3, "b", b""), Message(2, "b", b"")]]
    with pytest.raises(OutOfOrder, match="b at 2 ns after 3 ns"):
        list(merge_in_windows(sources, 100))


def test_a_trace_read_in_blocks_has_the_records_read_one_by_one(ended_run):
    path = ended_run / TRACE_FILE
    header, events = iter_trace(path)
    block_header, blocks = iter_trace_blocks(path, records=1000)
    assert block_header == header
    assert [tuple(rec) + (None,) * (4 - len(rec)) for block in blocks for rec in block] == \
        [tuple(ev) for ev in events]


@pytest.mark.parametrize("records", [
    [[5, "tick", "tick", 1], [4, "tick", "tick", 2]],          # back in time
    [[5, "tick", "tick", 1], "not a record"],
    [[5, "tick", 7]],                                          # a name that is no string
    [[-1, "tick", "tick"]],
])
def test_a_bad_trace_read_in_blocks_fails_as_read_one_by_one(tmp_path, records):
    path = tmp_path / "trace.msgpack"
    path.write_bytes(msgpack.packb({"format": "axebot-rtos-trace/1"}) + b"".join(map(msgpack.packb, records)))
    with pytest.raises(ValueError) as one_by_one:
        list(iter_trace(path)[1])
    with pytest.raises(ValueError) as in_blocks:
        list(iter_trace_blocks(path)[1])
    assert str(in_blocks.value) == str(one_by_one.value)


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=3, max_size=3), st.integers(1, 3))
def test_a_pwm_message_formatted_is_the_json_encoders(duties, changed):
    from axebot.foxglove_stream import _json, _pwm_json
    assert _pwm_json(duties, changed) == _json({"duty1": duties[0], "duty2": duties[1], "duty3": duties[2],
                                                "changed": changed})


@settings(max_examples=300, deadline=None)
@given(st.dictionaries(st.text(max_size=8), st.floats(allow_nan=True, allow_infinity=True) | st.integers(-9, 9),
                       max_size=6))
def test_a_dict_of_floats_formatted_is_the_json_encoders(values):
    from axebot.foxglove_stream import _FloatObject, _json
    assert _FloatObject(values)(values) == _json({k: float(v) for k, v in values.items()})
