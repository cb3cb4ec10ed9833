"""What the firmware's tasks share, and what each measures about itself.

In the C firmware these are globals with one writer each; readers take a copy.
``JobClock`` (``nodes/rtos/jobs.py``) is the firmware's own view of its timing
(release stamped by the ISR or at the wake-up, completion at the end of the loop
body), which it reports over CAN in TaskStats; the emulator's trace analysis is the
independent check.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from nodes.rtos import DelayUntilRef, delay_until
from nodes.rtos.jobs import JobClock

Vec3 = tuple[float, float, float]


@dataclass
class Trajectory:
    """Paper §6.2 with Eq. 8's typo fixed: x = r·cos(ωt), y = r·sin(ωt), θ fixed."""

    radius_m: float
    omega_radps: float
    theta_rad: float
    t0_ns: int


@dataclass
class SharedState:
    mode: str = "idle"                      # idle | point | trajectory | watchdog_stop
    stop_reason: str | None = None
    rejected_commands: dict[str, int] = field(default_factory=dict)   # frame name -> count (psoc.limits)
    last_rejection: str | None = None
    goal: Vec3 = (0.0, 0.0, 0.0)
    trajectory: Trajectory | None = None
    reference: Vec3 | None = None
    wheel_setpoints_radps: Vec3 = (0.0, 0.0, 0.0)
    wheel_speeds_radps: Vec3 = (0.0, 0.0, 0.0)
    saturation_scale: float = 1.0
    motor_iterations_since_kinematic: int = 0
    overspeed_cuts: int = 0                # motor periods in which the over-speed cut held every drive
    max_motor_iterations_per_kinematic: int = 0
    ranges_raw: list[int] = field(default_factory=lambda: [0xFF] * 8)
    range_cycles: int = 0
    range_invalid: int = 0
    bearing_deg: float | None = None
    compass_reads: int = 0
    compass_nacks: int = 0
    accel_g: tuple[float, float] = (0.0, 0.0)
    accel_reads: int = 0
    uart_lines: int = 0
    jobs: dict[str, JobClock] = field(default_factory=dict)


def periodic_jobs(fw, name: str, period_ticks: int, job_body):
    """``for (;;) { vTaskDelayUntil(&last, period); job(); }`` with each job timed."""
    job = fw.state.jobs[name]
    wake = DelayUntilRef(0)
    while True:
        yield delay_until(wake, period_ticks)
        job.released(fw.now())
        yield from job_body()
        job.completed(fw.now())
