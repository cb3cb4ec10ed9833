"""RTOS kernel speed: kernel events per wall second, and 60 virtual s of Table 2.

The task set is Table-2-like (paper §5): the kinematic controller (P3, released
every 50 ms by a timer ISR through a binary semaphore), the motor controller
(P2, 10 ms, same scheme), the GP2D02 distance task (P3, self-suspending: Vin low,
vTaskDelay(70), 3 ms of clocking), compass and accelerometer (P1, periodic with
xTaskDelayUntil, sharing an I2C mutex), UART telemetry (P0). Execution costs
are assumptions, not measurements.

Run: .venv/bin/python benchmarks/bench_rtos.py [--seconds 60] [--repeat 5]

Wall time is what a user waits; CPU time (process_time) is the figure to
compare across runs on the shared machine.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from nodes.rtos import (  # noqa: E402
    DelayUntilRef, Kernel, KernelConfig, PeriodicTimer, compute, delay, delay_until,
    give_from_isr, lock, take, unlock,
)

MS = 1_000_000
US = 1_000


def table2_kernel(config: KernelConfig) -> Kernel:
    k = Kernel(config)
    kin_sem = k.create_binary_semaphore("kin_release")
    mot_sem = k.create_binary_semaphore("motor_release")
    i2c = k.create_mutex("i2c")

    def released_by(sem, wcet_ns):
        def body():
            while True:
                yield take(sem)
                yield compute(wcet_ns)
        return body

    def timer_isr(sem):
        def isr():
            yield compute(2 * US)
            yield give_from_isr(sem)
        return isr

    def distance():
        while True:
            k.trace_pin("psoc.gp2d02_vin", 0)
            yield delay(70)
            yield compute(3 * MS)
            k.trace_pin("psoc.gp2d02_vin", 1)

    def i2c_sensor(period_ticks, wcet_ns):
        def body():
            ref = DelayUntilRef()
            while True:
                yield lock(i2c)
                yield compute(wcet_ns)
                yield unlock(i2c)
                yield delay_until(ref, period_ticks)
        return body

    def uart():
        ref = DelayUntilRef()
        while True:
            yield compute(2 * MS)
            yield delay_until(ref, 100)

    k.create_task("kinematic", 3, released_by(kin_sem, 2 * MS), stack_bytes=1024, release=kin_sem)
    k.create_task("motor", 2, released_by(mot_sem, 400 * US), stack_bytes=512, release=mot_sem)
    k.create_task("distance", 3, distance, stack_bytes=512, release="delay")
    k.create_task("compass", 1, i2c_sensor(100, 1500 * US), stack_bytes=512, release="delay")
    k.create_task("accel", 1, i2c_sensor(20, 300 * US), stack_bytes=512, release="delay")
    k.create_task("uart", 0, uart, stack_bytes=512, release="delay")
    k.create_interrupt("kin_timer", 5, timer_isr(kin_sem))
    k.create_interrupt("motor_timer", 5, timer_isr(mot_sem))
    PeriodicTimer(k, "kin_timer", 50 * MS)
    PeriodicTimer(k, "motor_timer", 10 * MS)
    return k


PROFILES = {
    "zero overhead": KernelConfig(),
    "Cortex-M3 costs": KernelConfig(context_switch_ns=4 * US, tick_isr_ns=3 * US,
                                    isr_entry_ns=500, isr_exit_ns=400),
}


def run(config: KernelConfig, seconds: int) -> tuple[float, float, int]:
    """(wall s, CPU s, trace records) of one run of ``seconds`` virtual seconds."""
    k = table2_kernel(config)
    cpu0 = time.process_time()
    t0 = time.perf_counter()
    k.run_until(seconds * 1_000_000_000)
    wall = time.perf_counter() - t0
    return wall, time.process_time() - cpu0, len(k.trace)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=int, default=60, help="virtual seconds per run")
    ap.add_argument("--repeat", type=int, default=3, help="runs per profile (best is kept)")
    args = ap.parse_args()
    print(f"| profile | virtual s | wall s (best of {args.repeat}) | CPU s (best) "
          "| real-time factor (wall) | trace events | kernel events/s (wall) |")
    print("|---|---|---|---|---|---|---|")
    for label, cfg in PROFILES.items():
        runs = [run(cfg, args.seconds) for _ in range(args.repeat)]
        wall = min(r[0] for r in runs)
        cpu = min(r[1] for r in runs)
        events = runs[0][2]
        print(f"| {label} | {args.seconds} | {wall:.3f} | {cpu:.3f} | {args.seconds / wall:.0f}x "
              f"| {events} | {events / wall:,.0f} |")


if __name__ == "__main__":
    main()
