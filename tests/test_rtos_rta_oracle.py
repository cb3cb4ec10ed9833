"""Our RTA against pyRTA (PyPI ``response-time-analysis``, Brandenburg, PROSA-derived)
as an independent oracle on random task sets (reference rtos.md §6 goal 2c).

Skipped when the package is not installed (it is a test-only dependency). Twins are
excluded because pyRTA drops an identical twin's interference (§0.7), and jitter is
zero because pyRTA measures from the actual arrival where we add J_i.
"""

import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from nodes.rtos.rta import RtaTask, response_times

pyrta = pytest.importorskip("response_time_analysis")
from response_time_analysis import fp, model  # noqa: E402

task_params = st.tuples(st.integers(5, 200), st.floats(0.01, 0.6), st.integers(1, 3))


@settings(max_examples=200, deadline=None)
@given(st.lists(task_params, min_size=1, max_size=6, unique=True))
def test_busy_window_rta_equals_pyrta(params):
    specs = [(period, max(1, int(share * period)), prio) for period, share, prio in params]
    assume(len(set(specs)) == len(specs))
    assume(sum(c / t for t, c, _ in specs) < 0.95)
    ours = response_times([RtaTask(f"t{i}", prio, c, t) for i, (t, c, prio) in enumerate(specs)])
    tasks = [model.Task(model.Periodic(t), model.FullyPreemptive(model.WCET(c)), None, model.Priority(prio))
             for t, c, prio in specs]
    taskset = model.TaskSet(tasks)
    for i, task in enumerate(tasks):
        theirs = fp.rta(taskset, task, model.IdealProcessor()).response_time_bound
        assert ours[f"t{i}"].rta_ns == theirs, (specs, i)
