"""The cortex-m3 node's speed: instructions per wall second of a core that never sleeps
(firmware/tests/spin.S) in grants of several lengths, the real-time factor of the C
battery monitor, alone and in a `point` run of the AxeBot (inline), side by side with the
Python battery monitor of examples/battery_monitor in the same run, and the mbed gateway
in C (firmware/gateway/) in a `point` run beside the Python mbed's run: the run's
real-time factor, and the gateway node's own (virtual time over the wall time spent in its
windows) with its MIPS.

Run: .venv/bin/python benchmarks/bench_cortex_m3.py [--seconds 10] (it builds the firmware first)
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from axebot.inline import InlineRun  # noqa: E402
from axebot.networks import resolve  # noqa: E402
from network import scenario as scenarios  # noqa: E402
from nodes.cortex_m3.node import CortexM3Node  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
BUILD = REPO / "firmware" / "build"


def node(elf: str) -> CortexM3Node:
    return CortexM3Node({"node": {"elf": str(BUILD / elf), "clock_hz": 100_000_000},
                         "can": {"bitrate": 1_000_000}}, None)


def mips(grant_ns: int, virtual_s: float) -> tuple[float, float]:
    n = node("spin.elf")
    t, end = 0, int(virtual_s * 1e9)
    wall = time.perf_counter()
    while t < end:
        t = n.advance(t, t + grant_ns, []).reached_ns
    wall = time.perf_counter() - wall
    return n.core.instructions / wall / 1e6, virtual_s / wall


def alone(virtual_s: float) -> float:
    n = node("battery_monitor.elf")
    t, end = 0, int(virtual_s * 1e9)
    wall = time.perf_counter()
    while t < end:
        step = n.advance(t, t + 10_000_000, [])
        t = step.reached_ns
    return virtual_s / (time.perf_counter() - wall)


def in_point_run(network: str | Path, virtual_s: float, role: str) -> tuple[float, float, float | None]:
    """(the run's real-time factor, ``role``'s alone, its MIPS if it is a cortex-m3 node):
    its share is the wall time spent in its windows."""
    with tempfile.TemporaryDirectory() as tmp:
        run = InlineRun(scenarios.load("point"), Path(tmp) / "run", virtual_s, topology=resolve(network))
        participant = run.participants[role]
        advance, spent = participant.advance, [0.0]

        def timed(*args):
            start = time.perf_counter()
            try:
                return advance(*args)
            finally:
                spent[0] += time.perf_counter() - start
        participant.advance = timed
        wall = time.perf_counter()
        run.run()
        wall = time.perf_counter() - wall
        core = getattr(participant, "core", None)
        return virtual_s / wall, virtual_s / spent[0], None if core is None else core.instructions / spent[0] / 1e6


def point_table(title: str, rows: list[tuple[str, str | Path, str]], virtual_s: float) -> None:
    print(f"\n| point run, inline, {virtual_s:g} virtual s, {title} | run's real-time factor "
          f"| the node's real-time factor | the node's MIPS |\n|---|---|---|---|")
    for label, net, role in rows:
        run_rtf, node_rtf, node_mips = in_point_run(net, virtual_s, role)
        print(f"| {label} | {run_rtf:.2f} | {node_rtf:.1f} | {'-' if node_mips is None else f'{node_mips:.2f}'} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0)
    args = parser.parse_args()
    if shutil.which("arm-none-eabi-gcc") is None:
        print("bench_cortex_m3: skipped, arm-none-eabi-gcc missing (apt-get install gcc-arm-none-eabi "
              "libnewlib-arm-none-eabi)")
        return
    subprocess.run(["make", "-s", "-C", str(REPO / "firmware"), f"PYTHON={sys.executable}"], check=True)
    print("| core that never sleeps, grant | MIPS | real-time factor at 100 MHz |\n|---|---|---|")
    for grant_us in (10, 100, 1000, 10_000):
        m, rtf = mips(grant_us * 1000, min(args.seconds, 0.5))
        print(f"| {grant_us} µs | {m:.2f} | {rtf:.4f} |")
    print(f"\nC battery monitor alone (10 ms grants, {args.seconds:g} virtual s): "
          f"real-time factor {alone(args.seconds):.1f}")
    os.chdir(REPO)
    c_net = REPO / "firmware" / "battery_monitor" / "network.toml"
    py_net = REPO / "examples" / "battery_monitor" / "battery_monitor" / "network.toml"
    point_table("node: battery", [
        ("AxeBot + C battery monitor (cortex-m3)", c_net, "battery"),
        ("AxeBot + Python battery monitor (KernelBoard)", py_net, "battery")], args.seconds)
    point_table("node: mbed", [
        ("AxeBot with the C gateway (cortex-m3, 96 MHz)", "axebot-c-gateway", "mbed"),
        ("AxeBot with the Python mbed (axebot-mbed)", "axebot", "mbed")], args.seconds)


if __name__ == "__main__":
    main()
