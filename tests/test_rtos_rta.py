"""Response-time analysis on hand-computed examples (nodes/rtos/rta.py)."""

from nodes.rtos.rta import Interferer, RtaTask, pip_blocking_ns, response_times
from tests.conftest import MS

US = 1_000


def bounds(tasks, interferers=(), **kw):
    return {name: r.rta_ns for name, r in response_times(tasks, interferers, **kw).items()}


def test_burns_wellings_three_tasks():
    # Burns & Wellings, "Real-Time Systems and Programming Languages", §13.5: R = 3, 6, 20
    tasks = [RtaTask("a", 3, 3, 7), RtaTask("b", 2, 3, 12), RtaTask("c", 1, 5, 20)]
    assert bounds(tasks) == {"a": 3, "b": 6, "c": 20}


def test_reference_worked_example_with_tick():
    # reference rtos.md §3.9: tick 5 µs every 1 ms; the reference prints w (5130 µs) for
    # the distance task; the response from its nominal release adds its jitter J = 72 ms.
    tasks = [
        RtaTask("kin", 3, 2 * MS, 50 * MS),
        RtaTask("dist", 3, 3100 * US, 100 * MS, jitter_ns=72 * MS),
        RtaTask("motorL", 2, 400 * US, 10 * MS),
        RtaTask("motorR", 2, 400 * US, 10 * MS),
        RtaTask("acc", 1, 300 * US, 20 * MS),
        RtaTask("compass", 1, 1500 * US, 100 * MS),
        RtaTask("uart", 1, 2 * MS, 100 * MS),
    ]
    got = bounds(tasks, [Interferer("tick", 1000 * US, 5 * US)])   # SysTick at 1 kHz, as analyse_taskset adds it
    assert got == {"kin": 5130 * US, "dist": 72 * MS + 5130 * US, "motorL": 5930 * US,
                   "motorR": 5930 * US, "acc": 9750 * US, "compass": 9750 * US, "uart": 9750 * US}


def test_identical_twins_both_interfere():
    # reference §0.7: pyRTA drops a twin and says 2400; correct is 400 + 400 + 2000 = 2800
    tasks = [RtaTask("motor", 2, 400, 10_000), RtaTask("motor2", 2, 400, 10_000), RtaTask("kin", 3, 2000, 50_000)]
    tasks[1] = RtaTask("motor", 2, 400, 10_000)  # same name and value: still two tasks
    results = response_times(tasks)
    assert results["motor"].rta_ns == 2800
    assert results["kin"].rta_ns == 2000


def test_lehoczky_busy_period_over_several_jobs():
    # Lehoczky 1990: C1=26 T1=70, C2=62 T2=100; R2 > T2, the worst job is the 5th: 118
    tasks = [RtaTask("hi", 2, 26, 70), RtaTask("lo", 1, 62, 100, deadline_ns=200)]
    results = response_times(tasks)
    assert results["lo"].rta_ns == 118
    assert results["lo"].busy_period_jobs == 7
    # the first job alone would give 114: the busy period matters
    assert results["hi"].rta_ns == 26


def test_release_jitter_of_higher_priority_task():
    # w = 6 + ceil((w + 5)/10)·1 → 8 (7 without the jitter)
    plain = bounds([RtaTask("h", 2, 1, 10), RtaTask("l", 1, 6, 20)])
    jittery = bounds([RtaTask("h", 2, 1, 10, jitter_ns=5), RtaTask("l", 1, 6, 20)])
    assert plain["l"] == 7 and jittery["l"] == 8
    # own jitter is added to the response measured from the nominal release
    assert bounds([RtaTask("h", 2, 1, 10, jitter_ns=5)])["h"] == 6


def test_self_suspension_counts_for_itself_and_as_jitter_for_others():
    # S: C=1, suspends up to 5, T=10 → R_S = 6 (suspension-oblivious for itself);
    # lower tasks see S with jitter R_S − C_S = 5 (Chen et al. 2019): as the previous test
    got = bounds([RtaTask("s", 2, 1, 10, suspension_ns=5), RtaTask("l", 1, 6, 20)])
    assert got == {"s": 6, "l": 8}


def test_blocking_and_context_switch_overhead():
    # C' = C + 2·Ccs for every job: hi 2000+20, lo 400+20 + hi 2020 + B 300
    got = bounds([RtaTask("hi", 3, 2000, 50_000), RtaTask("lo", 2, 400, 10_000, blocking_ns=300)],
                 context_switch_ns=10)
    assert got == {"hi": 2020, "lo": 300 + 420 + 2020}


def test_time_slicing_switch_per_tick_when_a_level_is_shared():
    # two equal-priority tasks: 2·(100 + 20) + one switch per 1000 ns tick: 240 + 10 = 250
    tasks = [RtaTask("a", 1, 100, 10_000), RtaTask("b", 1, 100, 10_000)]
    assert bounds(tasks, context_switch_ns=10, tick_period_ns=1000) == {"a": 250, "b": 250}
    assert bounds(tasks, context_switch_ns=10, tick_period_ns=1000, time_slicing=False) == {"a": 240, "b": 240}


def test_hardware_isr_interferes_with_every_task():
    isr = Interferer("timer", 1000, 50)
    assert bounds([RtaTask("t", 1, 900, 10_000)], [isr]) == {"t": 900 + 50}


def test_release_at_the_completion_instant_interferes_when_closed():
    # w = 10 ends exactly at hi's second release: textbook ⌈10/10⌉ = 1 → 10;
    # the emulated kernel takes the interrupt first: ⌊10/10⌋ + 1 = 2 → 15
    tasks = [RtaTask("hi", 2, 5, 10), RtaTask("lo", 1, 5, 30)]
    assert bounds(tasks)["lo"] == 10
    assert bounds(tasks, releases_at_completion_interfere=True)["lo"] == 15


def test_priority_zero_shares_the_idle_level():
    uart = [RtaTask("uart", 0, 100, 1000)]
    assert response_times(uart)["uart"].rta_ns == 100  # configIDLE_SHOULD_YIELD: idle costs nothing
    results = response_times(uart, idle_yields=False)
    assert results["uart"].rta_ns is None and "idle" in results["uart"].reason
    assert response_times(uart, time_slicing=False, idle_yields=False)["uart"].rta_ns == 100


def test_no_bound_without_arrival_model_or_when_overloaded():
    results = response_times([RtaTask("free", 3, 100, None), RtaTask("below", 1, 10, 1000),
                              RtaTask("above", 4, 10, 1000)])
    assert results["free"].rta_ns is None and "period" in results["free"].reason
    assert results["below"].rta_ns is None and "free" in results["below"].reason
    assert results["above"].rta_ns == 10
    over = response_times([RtaTask("a", 2, 60, 100), RtaTask("b", 1, 50, 100)])
    assert over["a"].rta_ns == 60
    assert over["b"].rta_ns is None and "utilisation" in over["b"].reason


def test_pip_blocking_bound():
    # (task, mutex, ceiling, length): ceiling below P_i does not block
    sections = [("l1", "m1", 3, 100), ("l1", "m2", 3, 50), ("l2", "m1", 3, 70), ("l3", "m3", 1, 999)]
    # per task: 100 + 70 = 170; per mutex: m1 100 + m2 50 = 150 → 150
    assert pip_blocking_ns(3, sections) == 150
    assert pip_blocking_ns(3, [("l1", "m1", 3, 100), ("l1", "m2", 3, 50)]) == 100
    assert pip_blocking_ns(2, []) == 0
