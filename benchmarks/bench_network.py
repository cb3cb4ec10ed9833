"""Real-time factor of the whole network, distributed and inline, side by side.

    .venv/bin/python benchmarks/bench_network.py [--seconds 10] [--repeat 2] [--json]

1. distributed: ``axebot up --scenario point --speed max --duration S``: five processes,
   Zenoh on loopback, 1 ms windows; wall time from the launcher's start to its exit
   (start-up and shutdown included) and the hub's own real-time factor (conducting only);
2. inline: the same participants, conductor and media in one process (network/inline.py).
Runs alternate so both see the same machine load; the ratio is reported per pair.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from network import scenario as scenarios
from network.inline import run_inline

AXEBOT = str(Path(sys.executable).parent / "axebot")


def distributed(seconds: float, run_dir: Path) -> dict:
    t0 = time.perf_counter()
    out = subprocess.run([AXEBOT, "up", "--scenario", "point", "--speed", "max", "--duration", str(seconds),
                          "--json", "--run-dir", str(run_dir)], capture_output=True, text=True, timeout=600)
    wall = time.perf_counter() - t0
    if out.returncode != 0:
        raise SystemExit(out.stderr)
    hub = json.loads((run_dir / "hub_stats.json").read_text())
    return {"wall_s": wall, "rtf_total": seconds / wall, "rtf_conducting": hub["real_time_factor"]}


def inline(seconds: float, run_dir: Path) -> dict:
    t0 = time.perf_counter()
    run_inline(scenarios.load("point"), run_dir, seconds)
    wall = time.perf_counter() - t0
    return {"wall_s": wall, "rtf_total": seconds / wall}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.repeat):
            d = distributed(args.seconds, Path(tmp) / f"d{k}")
            i = inline(args.seconds, Path(tmp) / f"i{k}")
            rows.append({"distributed": d, "inline": i, "inline_over_distributed": i["rtf_total"] / d["rtf_total"]})
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    print(f"point scenario, {args.seconds:g} virtual s, 1 ms windows\n")
    print("| run | distributed wall s | distributed x real time (total / conducting) | inline wall s | inline x real time | inline / distributed |")
    print("|---|---|---|---|---|---|")
    for k, r in enumerate(rows):
        d, i = r["distributed"], r["inline"]
        print(f"| {k + 1} | {d['wall_s']:.2f} | {d['rtf_total']:.2f} / {d['rtf_conducting']:.2f} | "
              f"{i['wall_s']:.2f} | {i['rtf_total']:.2f} | {r['inline_over_distributed']:.1f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
