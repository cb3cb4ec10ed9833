"""Plant speed: steps per second and real-time factor of the plant alone.

    .venv/bin/python benchmarks/bench_plant.py [--seconds 60] [--repeat 5] [--json]

Three loads, each from rest with the default scenario (axebot/scenarios/base/plant.toml):

* free      one advance_to() over the whole run (the integration loop alone);
* windows   advance_to() every 1 ms window with new duties each 10 ms (how the
            plant process was driven by the first version's fixed 1 ms windows);
* sensors   as windows, plus what the plant participant does: a sensor frame after
            every window (encoder counts, accelerometer volts, CMPS03 registers, the
            eight latched GP2D02 bytes), one GP2D02 latch every 74 ms and
            state_dict() every 10 ms (ground truth record).

The median of the repeats is reported (the machine is shared and noisy): CPU time of
this process (the plant's own cost) and wall time (what it got from the machine).

Accuracy: a hard manoeuvre (five duty triples with wheel reversals, 0.2 s each, for
6 s) at several steps against a 20 µs reference: final position and heading error.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from plant.model import Plant  # noqa: E402
from plant.params import base_section, with_values  # noqa: E402

MS = 1_000_000


def _duties(k: int) -> tuple[float, float, float]:
    return (0.4 + 0.1 * (k % 3), -0.5 + 0.05 * (k % 5), 0.2)


def free(plant: Plant, t_end: int) -> None:
    for i, d in enumerate(_duties(0)):
        plant.set_duty_signed(i, d)
    plant.advance_to(t_end)


def windows(plant: Plant, t_end: int, sensors: bool = False) -> None:
    t = 0
    k = 0
    while t < t_end:
        if t % (10 * MS) == 0:
            for i, d in enumerate(_duties(k)):
                plant.set_duty_signed(i, d)
            k += 1
            if sensors:
                plant.state_dict()
        if sensors and t % (74 * MS) == 0:
            plant.gp2d02_latch(k % 8, t)
        t += MS
        plant.advance_to(t)
        if sensors:                    # the plant participant's sensor frame, every window
            plant.encoder_counts()
            plant.accelerometer_volts()
            plant.cmps03_registers()
            plant.gp2d02_values()


LOADS = {
    "free": free,
    "windows": windows,
    "sensors": lambda plant, t_end: windows(plant, t_end, sensors=True),
}


def measure(load: str, seconds: float, repeat: int) -> dict[str, float]:
    """Median CPU time of the process (what the plant costs on a core of its own) and
    median wall time (what it got on the shared machine), over the repeats."""
    t_end = int(seconds * 1e9)
    cpus, walls = [], []
    for r in range(repeat):
        plant = Plant.from_scenario(base_section(), seed=r)
        w0, c0 = time.perf_counter(), time.process_time()
        LOADS[load](plant, t_end)
        cpus.append(time.process_time() - c0)
        walls.append(time.perf_counter() - w0)
    cpu, wall = statistics.median(cpus), statistics.median(walls)
    steps = t_end / plant.step_ns
    return {"load": load, "sim_s": seconds, "step_ms": plant.step_ns / MS, "cpu_s": cpu, "wall_s": wall,
            "steps_per_s": steps / cpu, "us_per_step": 1e6 * cpu / steps, "real_time_factor": seconds / cpu,
            "wall_real_time_factor": seconds / wall, "spread": (max(cpus) - min(cpus)) / cpu}


REVERSALS = ((0.6, -0.3, 0.2), (-0.8, 0.5, 0.5), (0.0, 0.0, 0.0), (0.3, 0.3, 0.3), (1.0, -1.0, 0.0))


def final_pose(step_ns: int) -> tuple[float, float, float]:
    plant = Plant.from_scenario(with_values(base_section(), step_ns=step_ns, floor__stiction_speed=0.002))
    for k in range(30):
        for i, d in enumerate(REVERSALS[k % len(REVERSALS)]):
            plant.set_duty_signed(i, d)
        plant.advance_to((k + 1) * 200 * MS)
    return plant.pose()


def accuracy(steps_ns=(250_000, 500_000, 1_000_000, 2_000_000)) -> list[dict[str, float]]:
    ref = final_pose(20_000)
    rows = []
    for h in steps_ns:
        x, y, th = final_pose(h)
        rows.append({"step_ms": h / MS, "position_error_mm": 1e3 * ((x - ref[0]) ** 2 + (y - ref[1]) ** 2) ** 0.5,
                     "heading_error_mrad": 1e3 * abs(th - ref[2])})
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="simulated seconds per run")
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    rows = [measure(load, args.seconds, args.repeat) for load in LOADS]
    errors = accuracy()
    if args.json:
        print(json.dumps({"python": platform.python_version(), "rows": rows, "accuracy": errors}, indent=1))
        return 0
    print(f"python {platform.python_version()}, {args.seconds:g} s simulated, median of {args.repeat}")
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print("| load | step | CPU µs/step | steps/s (CPU) | real-time factor (CPU) | (wall) | spread |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['load']} | {r['step_ms']:g} ms | {r['us_per_step']:.2f} | {r['steps_per_s']:,.0f} | "
              f"{r['real_time_factor']:.0f}× | {r['wall_real_time_factor']:.0f}× | {100 * r['spread']:.0f} % |")
    print("\n| step | position error | heading error |\n|---|---|---|")
    for e in errors:
        print(f"| {e['step_ms']:g} ms | {e['position_error_mm']:.3f} mm | {e['heading_error_mrad']:.2f} mrad |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
