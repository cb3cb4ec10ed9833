"""Trace → per-task metrics on a hand-written trace (nodes/rtos/analysis.py)."""

from nodes.rtos.analysis import analyse, cpu_segments, execution_intervals, state_intervals
from nodes.rtos.trace import TraceEvent as E

HEADER = {
    "kernel": {"tick_hz": 1000},
    "tasks": {"A": {"priority": 2, "period_ns": 1000, "deadline_ns": 150, "wcet_ns": 190},
              "B": {"priority": 1, "period_ns": None, "deadline_ns": None, "wcet_ns": None}},
    "run": {"end_ns": 1000},
}

# B runs 0..100, the timer ISR (100..110) releases A, which preempts B until it
# ends at 300; B resumes and ends its job at 500; a give at 800 finds A's
# semaphore full (lost); A is released again at 900 and still runs at the end.
EVENTS = [
    E(0, "task_create", "A", 2), E(0, "task_create", "B", 1), E(0, "task_create", "IDLE", 0),
    E(0, "task_state", "A", "blocked"), E(0, "release", "B"), E(0, "task_state", "B", "running"),
    E(100, "isr_enter", "timer_A"), E(105, "release", "A"), E(105, "task_state", "A", "ready"),
    E(110, "isr_exit", "timer_A"), E(110, "task_state", "B", "ready"), E(110, "task_state", "A", "running"),
    E(300, "job_end", "A"), E(300, "task_state", "A", "blocked"), E(300, "task_state", "B", "running"),
    E(500, "job_end", "B"), E(500, "task_state", "B", "blocked"), E(500, "task_state", "IDLE", "running"),
    E(800, "isr_enter", "timer_A"), E(800, "release_lost", "A"), E(802, "isr_exit", "timer_A"),
    E(900, "isr_enter", "timer_A"), E(900, "release", "A"), E(900, "task_state", "A", "ready"),
    E(902, "isr_exit", "timer_A"), E(902, "task_state", "IDLE", "ready"), E(902, "task_state", "A", "running"),
]


def test_job_metrics_from_release_to_job_end():
    m = analyse(HEADER, EVENTS)
    a, b = m.tasks["A"], m.tasks["B"]
    assert a.releases == 2 and b.releases == 1
    assert a.responses_ns == [195] and b.responses_ns == [500]
    assert a.jobs[0].start_latency_ns == 5 and a.jobs[1].start_latency_ns == 2
    assert a.jitter_ns == 0  # only completed jobs count: one job → no spread
    assert b.jitter_ns == 0
    assert a.preemptions == 0 and b.preemptions == 1
    assert a.lost_releases == 1 and b.lost_releases == 0
    assert a.deadline_misses == 1  # 195 > 150; the open job (900 + 150 > 1000) is not late yet
    assert "IDLE" not in m.tasks


def test_open_job_past_its_deadline_is_a_miss():
    m = analyse(HEADER, EVENTS, end_ns=1100)
    assert m.tasks["A"].deadline_misses == 2


def test_cpu_time_attribution():
    m = analyse(HEADER, EVENTS)
    assert m.tasks["B"].cpu_ns == 100 + 200
    assert m.tasks["A"].cpu_ns == 190 + 98
    assert m.isr_ns == {"timer_A": 10 + 2 + 2}
    assert m.idle_ns == 300 + 98
    assert m.busy_ns + m.idle_ns == 1000
    assert abs(m.utilisation - 0.602) < 1e-12
    js = m.to_json()
    assert js["tasks"]["A"]["response_us"] == {"min": 0.195, "mean": 0.195, "max": 0.195}
    assert js["isr_us"]["timer_A"] == 0.014


def test_segments_never_overlap_and_cover_the_run():
    segs = cpu_segments(EVENTS, 1000)
    assert segs[0].start_ns == 0 and segs[-1].end_ns == 1000
    assert all(x.end_ns == y.start_ns for x, y in zip(segs, segs[1:]))
    assert execution_intervals(HEADER, EVENTS)["A"] == [(110, 300), (902, 1000)]
    assert execution_intervals(HEADER, EVENTS)["timer_A"] == [(100, 110), (800, 802), (900, 902)]


def test_state_intervals_start_ready_at_creation():
    states = state_intervals(HEADER, EVENTS)
    assert states["B"] == [(0, 110, "running"), (110, 300, "ready"), (300, 500, "running"),
                           (500, 1000, "blocked")]
    assert states["A"][0] == (0, 105, "blocked")


def test_queued_release_starts_when_previous_job_ends():
    # a second release while the first job runs: FIFO; the second job starts at job_end
    events = [
        E(0, "task_create", "A", 2), E(0, "release", "A"), E(0, "task_state", "A", "running"),
        E(50, "release", "A"), E(120, "job_end", "A"), E(200, "job_end", "A"),
        E(200, "task_state", "A", "blocked"),
    ]
    m = analyse({"tasks": {"A": {"priority": 2, "deadline_ns": 100}}}, events)
    a = m.tasks["A"]
    assert a.responses_ns == [120, 150]
    assert [j.start_latency_ns for j in a.jobs] == [0, 70]
    assert a.jitter_ns == 70
    assert a.deadline_misses == 2
