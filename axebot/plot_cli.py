"""``axebot plot RUN``: draw a finished run's figures (``pose.png``, and ``path.png`` for a
circle) into its directory.

``axebot up`` prints the summary first and then starts this command in the background
(:func:`draw_later`): matplotlib takes a second or two, which the user does not wait
for, and the launcher's memory never holds a table whole. Each figure appears under its
name only once it is whole (``axebot/report.py``'s ``save_figure``).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from network import run_files, runs
from network.errors import UserError

if TYPE_CHECKING:
    from axebot.recording_job import RecordingJob

PLOT_LOG = "plot.log"          # in the run's logs/: what the background plotter said


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("plot", help="draw a finished run's plots into its directory", description=(
        "Draw the figures of a finished run (pose.png: x, y, theta against virtual time; path.png for a "
        "circle; a fleet's arena from above) from its files, and print their paths."))
    p.add_argument("run_dir", type=Path, metavar="RUN", help="the run's directory (runs/<id>)")
    p.set_defaults(func=run_plot)


def run_plot(args: argparse.Namespace) -> int:
    for path in draw(args.run_dir):
        print(path)
    return 0


def draw(run_dir: Path) -> list[str]:
    """The run's figures, drawn now; a clear UserError for a directory that holds no run."""
    from axebot.report import summarise
    if not (run_dir / run_files.SCENARIO).is_file():
        raise UserError(f"{run_dir}: no run here (no {run_files.SCENARIO})")
    try:
        return summarise(run_dir, plot=True).get("plots", [])
    except (OSError, ValueError, KeyError) as err:
        raise UserError(f"{run_dir}: cannot plot this run ({type(err).__name__}: {err})") from None


def draw_later(run_dir: Path) -> subprocess.Popen:
    """``axebot plot run_dir`` in a process of its own, in its own session (a Ctrl-C at
    the launcher's terminal after the run does not cut a figure short); it says what it
    did in ``logs/plot.log``."""
    logs = run_dir / "logs"
    logs.mkdir(exist_ok=True)
    with open(logs / PLOT_LOG, "wb") as log:
        proc = subprocess.Popen([sys.executable, "-m", "axebot", "plot", str(run_dir)], stdin=subprocess.DEVNULL,
                                stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    if (run_dir / runs.RUN_FILE).exists():
        runs.update_run(run_dir, plot_pid=proc.pid)        # who waits for the figures waits for it
    return proc


def summary_then_plots(run_dir: Path, say: Any, json_summary: bool,
                       recording: "RecordingJob | None" = None) -> dict[str, Any]:
    """What ``axebot up`` does once a run has ended: the summary printed at once, its
    figures drawn afterwards in the background; ``recording`` writes ``run.mcap`` beside
    the summary (``axebot/recording_job.py``), whole before this returns."""
    from axebot.report import summarise
    if recording is not None:
        recording.start()
    try:
        summary = summarise(run_dir, plots_later=True, recording=recording.wait if recording else None)
    finally:
        if recording is not None:
            recording.wait()
    print(json.dumps(summary, sort_keys=True), flush=True) if json_summary else say(summary["text"])
    if summary.get("plots"):
        draw_later(run_dir)
    return summary
