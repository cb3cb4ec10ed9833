"""Task sets with bodies: semaphores between tasks, mutex blocking in the RTA."""

import pytest

from network.errors import ConfigError
from nodes.rtos.analysis import analyse
from nodes.rtos.taskset import analyse_taskset, parse_taskset, run_taskset, trace_header

MS = 1_000_000


def test_producer_consumer_through_a_semaphore():
    taskset = parse_taskset({
        "kernel": {"tick_hz": 1000},
        "task": [
            {"name": "producer", "priority": 2, "body": [{"compute_us": 200}, {"give": "data"}, {"delay_ms": 5}]},
            {"name": "consumer", "priority": 3, "body": [{"take": "data"}, {"compute_us": 100}]},
            {"name": "logger", "priority": 1, "period_ms": 10, "wcet_us": 50},
        ],
    }, "pc")
    header, events = run_taskset(taskset, 100 * MS)
    metrics = analyse(header, events)
    consumer = metrics.tasks["consumer"]
    gives = sum(1 for ev in events if ev.kind == "sem_give" and ev.name == "data")
    assert consumer.releases == gives >= 19
    assert consumer.responses_ns and max(consumer.responses_ns) == 100_000  # P3 preempts the giver at once
    rta = analyse_taskset(taskset)
    assert rta["consumer"].rta_ns is None and "data" in rta["consumer"].reason
    assert rta["logger"].rta_ns is None and "consumer" in rta["logger"].reason
    assert trace_header(taskset)["tasks"]["consumer"]["release"] == "take"


def test_mutex_blocking_is_in_the_bound():
    taskset = parse_taskset({
        "kernel": {"tick_hz": 1000},
        "task": [
            {"name": "hi", "priority": 3,
             "body": [{"lock": "bus"}, {"compute_us": 100}, {"unlock": "bus"}, {"delay_ms": 3}]},
            {"name": "lo", "priority": 1, "offset_ms": 0.5,
             "body": [{"lock": "bus"}, {"compute_us": 1800}, {"unlock": "bus"}, {"delay_ms": 4}]},
        ],
    }, "mutex")
    rta = analyse_taskset(taskset)
    # hi: C = 100 µs, B = lo's 1.8 ms critical section (priority inheritance)
    assert rta["hi"].rta_ns == 100_000 + 1_800_000
    header, events = run_taskset(taskset, 200 * MS)
    hi = analyse(header, events).tasks["hi"]
    assert max(hi.responses_ns) > 500_000  # hi was blocked by lo at least once
    assert max(hi.responses_ns) <= rta["hi"].rta_ns
    assert any(ev.kind == "priority" and ev.name == "lo" for ev in events)  # inheritance happened


def test_scheduler_suspension_blocks_every_higher_task_and_is_in_the_bound():
    taskset = parse_taskset({
        "kernel": {"tick_hz": 1000},
        "task": [
            {"name": "hi", "priority": 3, "period_ms": 4, "wcet_us": 100, "offset_ms": 1.5},
            {"name": "lo", "priority": 1, "offset_ms": 0.5,
             "body": [{"suspend_all": True}, {"compute_us": 1500}, {"resume_all": True}, {"delay_ms": 3}]},
        ],
    }, "lock")
    rta = analyse_taskset(taskset)
    # hi: C = 100 µs, B = lo's 1.5 ms with the scheduler suspended (no mutex needed)
    assert rta["hi"].rta_ns == 100_000 + 1_500_000
    header, events = run_taskset(taskset, 200 * MS)
    hi = analyse(header, events).tasks["hi"]
    assert max(hi.responses_ns) > 1_000_000  # released inside lo's section at least once
    assert max(hi.responses_ns) <= rta["hi"].rta_ns
    assert any(ev.kind == "tick_pended" for ev in events)


@pytest.mark.parametrize("body, match", [
    ([{"suspend_all": True}, {"delay_ms": 1}, {"resume_all": True}], "delay with the scheduler suspended"),
    ([{"compute_us": 10}, {"resume_all": True}], "resume_all without"),
    ([{"suspend_all": True}, {"compute_us": 10}], "without its resume_all"),
    ([{"suspend_all": 1}, {"compute_us": 10}, {"resume_all": True}], "suspend_all = true"),
])
def test_scheduler_suspension_steps_are_checked(body, match):
    with pytest.raises(ConfigError, match=match):
        parse_taskset({"task": [{"name": "t", "priority": 1, "body": body}]}, "bad")
