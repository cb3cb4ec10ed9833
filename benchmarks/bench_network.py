"""Real-time factor of the whole network, distributed and inline, side by side.

    .venv/bin/python benchmarks/bench_network.py [--seconds 10] [--repeat 2] [--paced 60] [--json]

1. distributed: ``axebot up --scenario point --speed max --duration S``: five processes,
   Zenoh on loopback, event-driven windows; wall time from the launcher's start to its
   exit (start-up and shutdown included) and the hub's own real-time factor (conducting);
2. inline: ``axebot up --inline``, the same participants, conductor and media in one process.
Runs alternate so both see the same machine load; the ratio is reported per pair. Each
distributed run also gives the sync rounds per virtual second, the worst sample age and
actuation delay, and where a round's wall time goes (every process writes its own
``profile/<role>.json``). ``--paced S`` adds one ``--speed 1`` run of S virtual seconds
(``--paced-robots N``: a fleet of N, each robot driving as in bench_fleet.py) and reports its lag percentiles.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from axebot.networks import resolve
from network import run_files
from nodes.psoc import TRACE_FILE

NODES = resolve("axebot").roles()

AXEBOT = str(Path(sys.executable).parent / "axebot")


def up(seconds: float, run_dir: Path, *extra: str) -> tuple[float, dict]:
    t0 = time.perf_counter()
    out = subprocess.run([AXEBOT, "up", "--scenario", "point", "--duration", str(seconds), "--json",
                          "--run-dir", str(run_dir), *extra], capture_output=True, text=True, timeout=1800)
    wall = time.perf_counter() - t0
    if out.returncode != 0:
        raise SystemExit(out.stderr)
    return wall, json.loads((run_dir / run_files.HUB_STATS).read_text())


def round_profile(run_dir: Path, rounds: int) -> dict:
    """µs of wall time per round: the hub's planning and routing, the nodes' models and
    msgpack, and the rest of the exchange (Zenoh, loopback TCP, process switches)."""
    hub = json.loads((run_dir / "profile" / "hub.json").read_text())["parts_s"]
    nodes = {r: json.loads((run_dir / "profile" / f"{r}.json").read_text())["parts_s"] for r in NODES}
    models = sum(n.get("model", 0.0) for n in nodes.values())
    codec = sum(n.get("codec", 0.0) for n in nodes.values())
    puts = sum(n.get("zenoh_put", 0.0) for n in nodes.values())
    per = 1e6 / rounds
    return {"hub_plan_us": hub.get("plan", 0) * per, "hub_route_us": hub.get("route", 0) * per,
            "models_us": models * per, "msgpack_us": codec * per,
            "zenoh_and_switches_us": (hub.get("exchange", 0) - models - codec) * per,
            "of_which_node_puts_us": puts * per,
            "models_by_role_us": {r: n.get("model", 0.0) * per for r, n in nodes.items()}}


def lateness(hub: dict) -> dict:
    late = hub["delivery_lateness"]
    return {"sample_age_max_ns": late["sensor_sample"]["max_ns"], "actuation_delay_max_ns": late["actuation"]["max_ns"],
            "can_max_ns": late["can"]["max_ns"], "ethernet_max_ns": late["ethernet"]["max_ns"]}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument("--paced", type=float, default=0.0, help="virtual seconds of one --speed 1 run (0: none)")
    parser.add_argument("--paced-robots", type=int, default=1,
                        help="robots in the --paced run (bench_fleet.py's fleet scenario; default 1)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    rows, paced = [], None
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.repeat):
            d_dir, i_dir = Path(tmp) / f"d{k}", Path(tmp) / f"i{k}"
            d_wall, d = up(args.seconds, d_dir, "--speed", "max")
            i_wall, i = up(args.seconds, i_dir, "--speed", "max", "--inline")
            rows.append({"distributed": {"wall_s": d_wall, "rtf_total": args.seconds / d_wall,
                                         "rtf_conducting": d["real_time_factor"],
                                         "rounds_per_virtual_s": d["rounds_per_virtual_s"],
                                         **lateness(d), "round_profile": round_profile(d_dir, d["rounds"])},
                         "inline": {"wall_s": i_wall, "rtf_total": args.seconds / i_wall,
                                    "rtf_conducting": i["real_time_factor"]},
                         "same_files": all((d_dir / f).read_bytes() == (i_dir / f).read_bytes() for f in
                                           (run_files.TELEMETRY, run_files.GROUND_TRUTH, run_files.CAN_LOG, TRACE_FILE))})
        if args.paced:
            fleet_args: tuple[str, ...] = ()
            if args.paced_robots > 1:        # every robot with work of its own, as bench_fleet gives it
                from bench_fleet import scenario_text
                scenario = Path(tmp) / f"fleet{args.paced_robots}.toml"
                scenario.write_text(scenario_text(args.paced_robots))
                fleet_args = ("--scenario", str(scenario))
            _, p = up(args.paced, Path(tmp) / "paced", "--speed", "1", *fleet_args)
            paced = {"virtual_s": args.paced, "robots": args.paced_robots, **p["paced_lag"],
                     "rounds_per_virtual_s": p["rounds_per_virtual_s"], "real_time_factor": p["real_time_factor"]}
    if args.json:
        print(json.dumps({"runs": rows, "paced": paced}, indent=2))
        return 0
    print(f"point scenario, {args.seconds:g} virtual s, event-driven windows\n")
    print("| run | distributed wall s | distributed × real time (total / conducting) | inline wall s "
          "| inline × real time (total / conducting) | inline / distributed (conducting) | rounds per virtual s "
          "| sample age, actuation delay (max) | same files |")
    print("|---|---|---|---|---|---|---|---|---|")
    for k, r in enumerate(rows):
        d, i = r["distributed"], r["inline"]
        print(f"| {k + 1} | {d['wall_s']:.2f} | {d['rtf_total']:.2f} / {d['rtf_conducting']:.2f} | "
              f"{i['wall_s']:.2f} | {i['rtf_total']:.2f} / {i['rtf_conducting']:.2f} | "
              f"{i['rtf_conducting'] / d['rtf_conducting']:.1f} | {d['rounds_per_virtual_s']:.0f} | "
              f"{d['sample_age_max_ns']} ns, {d['actuation_delay_max_ns']} ns | {r['same_files']} |")
    print("\nwall time per distributed round, µs (run 1):\n")
    prof = rows[0]["distributed"]["round_profile"]
    print("| hub planning | hub routing | models | msgpack | Zenoh, TCP and process switches | (node puts) |")
    print("|---|---|---|---|---|---|")
    print(f"| {prof['hub_plan_us']:.0f} | {prof['hub_route_us']:.0f} | {prof['models_us']:.0f} "
          f"({', '.join(f'{r} {v:.0f}' for r, v in prof['models_by_role_us'].items())}) | {prof['msgpack_us']:.0f} | "
          f"{prof['zenoh_and_switches_us']:.0f} | {prof['of_which_node_puts_us']:.0f} |")
    if paced:
        print(f"\npaced --speed 1, {paced['robots']} robot(s), {paced['virtual_s']:g} virtual s: "
              f"lag p50 {paced['p50_ms']:.3f} ms, "
              f"p99 {paced['p99_ms']:.3f} ms, max {paced['max_ms']:.3f} ms (at {paced['max_at_s']:.3f} virtual s) "
              f"over {paced['samples']} rounds")
    return 0


if __name__ == "__main__":
    sys.exit(main())
