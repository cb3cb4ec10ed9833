"""Peak memory of a whole inline run against its length, and the share of its wall time
that follows the run (run.mcap, the summary).

Each length runs ``axebot up --inline --scenario point --speed max --duration D`` as a
child of its own under ``/usr/bin/time -v`` (its peak RSS, "Maximum resident set size"),
its resident memory sampled from ``/proc/<pid>/status`` meanwhile. ``hub_stats.json``
is written when the loop has ended, so the wall time from its modification time to the
child's exit (``wait`` returns at once) is the end-of-run work. The figures are side by side in one run; the ratio is against the
first length.

    .venv/bin/python benchmarks/bench_memory.py --durations 60 300 900 3600
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SAMPLE_S = 0.1


def rss_kb(pid: int) -> int | None:
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except (FileNotFoundError, ProcessLookupError):
        return None
    return None


def run(duration_s: float, run_dir: Path) -> dict:
    cmd = ["/usr/bin/time", "-v", sys.executable, "-m", "axebot", "up", "--inline", "--scenario", "point",
           "--speed", "max", "--duration", f"{duration_s:g}", "--run-dir", str(run_dir)]
    started = time.time()
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    child = None
    samples: list[tuple[float, int]] = []
    while True:
        if child is None:
            kids = Path(f"/proc/{proc.pid}/task/{proc.pid}/children")
            try:
                child = int(kids.read_text().split()[0])
            except (FileNotFoundError, IndexError, ValueError):
                pass
        if child is not None:
            kb = rss_kb(child)
            if kb is not None:
                samples.append((time.time() - started, kb))
        try:
            proc.wait(timeout=SAMPLE_S)
            break
        except subprocess.TimeoutExpired:
            pass
    ended = time.time()
    err = proc.stderr.read()
    if proc.returncode != 0:
        raise SystemExit(f"axebot up --duration {duration_s:g} failed:\n{err[-2000:]}")
    peak = int(re.search(r"Maximum resident set size \(kbytes\): (\d+)", err).group(1))
    cpu = sum(float(m) for m in re.findall(r"(?:User|System) time \(seconds\): ([\d.]+)", err))
    stats = run_dir / "hub_stats.json"
    loop_end = stats.stat().st_mtime if stats.exists() else ended
    in_run = [kb for t, kb in samples if t <= loop_end - started]
    return {"duration_s": duration_s, "wall_s": ended - started, "cpu_s": cpu, "peak_rss_mb": peak / 1024,
            "run_rss_mb": {"at_quarter": _at(in_run, 0.25), "at_half": _at(in_run, 0.5), "at_end": _at(in_run, 1.0)},
            "end_of_run_s": ended - loop_end, "end_of_run_share": (ended - loop_end) / (ended - started)}


def _at(samples: list[int], fraction: float) -> float | None:
    return None if not samples else samples[min(len(samples) - 1, int(fraction * (len(samples) - 1)))] / 1024


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--durations", type=float, nargs="+", default=[60, 300, 900])
    ap.add_argument("--json", type=Path, help="also write the results here")
    args = ap.parse_args()
    results = []
    with tempfile.TemporaryDirectory(prefix="bench-memory-") as tmp:
        for d in args.durations:
            r = run(d, Path(tmp) / f"run{d:g}")
            results.append(r)
            print(json.dumps(r), flush=True)
    base = results[0]["peak_rss_mb"]
    print("\n| virtual s | wall s | CPU s | peak RSS MB | × the first | RSS in the run (¼, ½, end) MB "
          "| end of run s | share of wall |")
    print("|---|---|---|---|---|---|---|---|")
    for r in results:
        q = r["run_rss_mb"]
        print(f"| {r['duration_s']:g} | {r['wall_s']:.1f} | {r['cpu_s']:.1f} | {r['peak_rss_mb']:.1f} | "
              f"{r['peak_rss_mb'] / base:.2f} | {q['at_quarter']:.1f}, {q['at_half']:.1f}, {q['at_end']:.1f} | "
              f"{r['end_of_run_s']:.2f} | {100 * r['end_of_run_share']:.1f} % |")
    if args.json:
        args.json.write_text(json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
