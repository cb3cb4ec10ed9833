"""After a run: errors against the ground truth, task statistics, the paper's figures.

Works only from the files the run wrote (``scenario.json``, ``ground_truth.csv``,
``telemetry.csv``, ``inputs.jsonl``, ``psoc_trace.msgpack``), so it needs no
process and gives the same answer every time it is asked.

- point stabilisation (§6.1): final position and orientation error of the ground
  truth against the last goal; Fig. 7-style x, y, θ against time;
- trajectory tracking (§6.2): RMS and maximum distance between the ground truth
  and the reference p(t) after the transient; Fig. 8-style path in the plane;
- the PSoC's tasks: measured response times from the kernel trace beside the
  response-time analysis of the configured task table (as ``axebot schedule``);
- a fleet (``[fleet] robots`` > 1): all of it for each robot, from its own directory
  against its own goals, and how near the robots came to each other
  (``axebot/fleet_report.py``).
"""

from __future__ import annotations

import csv
import json
import math
from functools import cached_property
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator

from network.fleet import robot_count, robot_dir, robot_scenario
from network.inputs_log import INPUTS_FILE, as_scenario_steps, read_inputs
from network.rounding import rounded
from nodes.psoc import TRACE_FILE
from network import run_files

POSE_KEYS = ("x_m", "y_m", "theta_rad")
ODO_KEYS = ("odom_x_m", "odom_y_m", "odom_theta_rad")
DEFAULT_TRANSIENT_S = 10.0
PLOT_ROWS = 20_000          # rows a figure draws at most: all of a run to 166 virtual s, a run of any length in flat memory


def read_csv(path: Path) -> list[dict[str, float]]:
    return list(iter_csv(path))


def iter_csv(path: Path) -> Iterator[dict[str, float]]:
    """A table's rows one at a time, as :func:`read_csv` has them."""
    with open(path, newline="") as src:
        for row in csv.DictReader(src):
            yield {k: float(v) for k, v in row.items()}


def thinned(rows: Iterable[dict[str, float]], most: int = PLOT_ROWS) -> list[dict[str, float]]:
    """Every row while there are at most ``most``; past that every 2nd, then 4th, ... row,
    and the last, in one pass holding at most ``most + 1`` rows (a figure of a few hundred
    pixels across shows no more)."""
    kept: list[dict[str, float]] = []
    stride, row, index = 1, None, -1
    for index, row in enumerate(rows):
        if index % stride == 0:
            kept.append(row)
            if len(kept) > most:
                kept, stride = kept[::2], stride * 2
    if row is not None and index % stride:
        kept.append(row)
    return kept


def last_row(path: Path) -> dict[str, float] | None:
    """A table's last row, in one pass that holds one row."""
    row = None
    for row in iter_csv(path):
        pass
    return row


def commands(scenario: dict[str, Any], inputs_path: Path, robot: int = 1) -> list[tuple[float, str, dict[str, Any]]]:
    """Every goal and trajectory robot ``robot`` was told, as ``(t_s, kind, values)`` in time
    order: its mission steps at their ``at_s`` and the CLI's goals for it at their virtual
    time (a logged input without ``robot`` is robot 1's)."""
    told = []
    live, _ = as_scenario_steps(read_inputs(inputs_path))
    mine = [step for step in live if step.get("robot", 1) == robot]
    for step in [*robot_scenario(scenario, robot)["mission"], *mine]:
        t_s = float(step.get("at_s", 0.0))
        if "goal" in step:
            told.append((t_s, "goal", dict(zip(POSE_KEYS, step["goal"]))))
        elif "trajectory" in step:
            told.append((t_s, "trajectory", dict(step["trajectory"])))
    return sorted(told, key=lambda c: c[0])     # stable: a CLI goal at a step's instant comes after it


def last_command(told: list[tuple[float, str, dict[str, Any]]], end_s: float) -> tuple[str, dict[str, Any]] | None:
    """What the robot was last told before the run ended at ``end_s``."""
    before = [(kind, values) for t_s, kind, values in told if t_s <= end_s]
    return before[-1] if before else None


def scenario_title(scenario: dict[str, Any]) -> str:
    """The scenario's name and, if it has one, its description: the plots of a run say
    what was run, not what the paper's figure was."""
    name = scenario.get("name") or "scenario"
    description = scenario.get("description")
    return f"AxeBot {name}: {description}" if description else f"AxeBot scenario {name}"


def circle_point(traj: dict[str, Any], t_s: float) -> tuple[float, float, float]:
    """p(t) of §6.2 (Eq. 8 with sin for y)."""
    a = traj["omega_radps"] * t_s
    return traj["radius_m"] * math.cos(a), traj["radius_m"] * math.sin(a), traj.get("theta_rad", 0.0)


def tracking_errors(truth: Iterable[dict[str, float]], traj: dict[str, Any], t0_ns: int,
                    transient_s: float) -> dict[str, float] | None:
    # one pass, a sum and a maximum for a table of any length: the figures the list of errors gave
    # (its sum() added them one by one, as here, on the Python 3.11 the project runs)
    count, squares, most = 0, 0.0, None
    for row in truth:
        t_s = (row["t_ns"] - t0_ns) / 1e9
        if t_s >= transient_s:
            x, y, _ = circle_point(traj, t_s)
            error = math.hypot(row["x_m"] - x, row["y_m"] - y)
            count += 1
            squares += error * error
            most = error if most is None else max(most, error)
    if not count:
        return None
    return {"rms_m": math.sqrt(squares / count), "max_m": most, "after_s": transient_s, "samples": count}


READ_KINDS = frozenset({"release", "job_end", "pin", "task_state"})      # what PaperClaims.feed_all looks at


class PaperClaims:
    """The §5–§6 claims, measured on the kernel trace one record at a time.

    - "after each iteration the low-level controllers perform at most five
      iterations": motor jobs completed between two kinematic releases;
    - "the other sensors acquire within the 70 ms": compass and accelerometer jobs
      that end while the distance task is blocked with Vin low, i.e. in the
      conversion wait (its short idle block has Vin high and does not count).
    """

    def __init__(self) -> None:
        self.per_kinematic = self.most = self.inside = self.total = 0
        self.vin_low = self.distance_blocked = False

    def feed_all(self, events: Iterable) -> None:
        """Each record (a TraceEvent or the file's ``[t_ns, kind, name, arg]`` list) in turn."""
        for ev in events:
            kind = ev[1]
            if kind not in READ_KINDS:
                continue
            name = ev[2]
            if kind == "release" and name == "kinematic":
                self.most, self.per_kinematic = max(self.most, self.per_kinematic), 0
            elif kind == "job_end" and name == "motor":
                self.per_kinematic += 1
            elif kind == "pin" and name == "psoc.gp2d02_vin":
                self.vin_low = (ev[3] if len(ev) > 3 else None) == 0
            elif kind == "task_state" and name == "distance":
                self.distance_blocked = (ev[3] if len(ev) > 3 else None) == "blocked"
            elif kind == "job_end" and name in ("compass", "accelerometer"):
                self.total += 1
                self.inside += self.distance_blocked and self.vin_low

    def to_json(self) -> dict[str, Any]:
        return {"max_motor_iterations_per_kinematic": max(self.most, self.per_kinematic),
                "sensor_jobs_during_distance_block": self.inside, "sensor_jobs": self.total}


def task_report(run_dir: Path, scenario: dict[str, Any]) -> tuple[dict[str, Any] | None, int | None]:
    """Per-task statistics and the trajectory's start instant, from the PSoC trace."""
    path = run_dir / TRACE_FILE
    if not path.exists():
        return None, None
    from nodes.psoc.config import load_psoc_config
    from nodes.psoc.trace_header import firmware_taskset
    from axebot.schedule import schedule_report
    from nodes.rtos.taskset import analyse_taskset
    from nodes.rtos.trace import iter_trace_blocks
    from nodes.rtos.trace_summary import TraceSummary

    # one pass over the trace, a block of records at a time: a run of any length in flat memory
    header, blocks = iter_trace_blocks(path)
    metrics, claims, t0 = TraceSummary(header), PaperClaims(), None
    for block in blocks:
        metrics.feed_all(block)
        claims.feed_all(block)
        if t0 is None:
            t0 = next((rec[0] for rec in block if rec[1] == "mark" and rec[2] == "trajectory_start"), None)
    report = schedule_report(metrics, analyse_taskset(firmware_taskset(load_psoc_config(scenario))))
    report["claims"] = claims.to_json()
    return report, t0


class RobotRun:
    """One robot's part of a summary and what its plots are drawn from: its tables are read
    whole only when asked for (a plot, a fleet's gaps), never for the summary itself."""

    def __init__(self, summary: dict[str, Any], end_s: float, files: Path,
                 told: list[tuple[float, str, dict[str, Any]]], reference: tuple[dict[str, Any], int] | None) -> None:
        self.summary = summary          # ground_truth, odometry, tasks, goals, goal and errors or tracking
        self.end_s = end_s              # the last ground-truth instant
        self.has_truth = summary["ground_truth"] is not None
        self.files = files
        self.told = told
        self.reference = reference

    @cached_property
    def truth(self) -> list[dict[str, float]]:
        return read_csv(self.files / run_files.GROUND_TRUTH)

    @cached_property
    def telemetry(self) -> list[dict[str, float]]:
        # a network whose goal node keeps no telemetry.csv (the AxeBot's NetPC does) has no odometry here
        path = self.files / run_files.TELEMETRY
        return read_csv(path) if path.exists() else []

    def plotted(self) -> tuple[list[dict[str, float]], list[dict[str, float]]]:
        """The ground truth and the telemetry as a figure draws them (:func:`thinned`)."""
        telemetry = self.files / run_files.TELEMETRY
        return (thinned(iter_csv(self.files / run_files.GROUND_TRUTH)),
                thinned(iter_csv(telemetry)) if telemetry.exists() else [])


def robot_run(run_dir: Path, scenario: dict[str, Any], robot: int = 1) -> RobotRun:
    """Robot ``robot``'s part of the summary, from the files in its own directory
    (``network.fleet.robot_dir``), its mission steps and the CLI's commands for it."""
    files = robot_dir(run_dir, robot)
    # the last rows, each table read once a row at a time: a run of any length in flat memory
    # a network without a world (no passive node) keeps no ground_truth.csv
    last_truth = last_row(files / run_files.GROUND_TRUTH) if (files / run_files.GROUND_TRUTH).exists() else None
    # a network whose goal node keeps no telemetry.csv (the AxeBot's NetPC does) has no odometry here
    last_telemetry = last_row(files / run_files.TELEMETRY) if (files / run_files.TELEMETRY).exists() else None
    gt = {k: last_truth[k] for k in POSE_KEYS} if last_truth else None
    odo = {k: last_telemetry[o] for k, o in zip(POSE_KEYS, ODO_KEYS)} if last_telemetry else None
    end_s = last_truth["t_ns"] / 1e9 if last_truth else 0.0
    summary: dict[str, Any] = {"ground_truth": gt, "odometry": odo}
    tasks, t0 = task_report(files, scenario)
    if tasks is not None:
        summary["tasks"] = tasks["tasks"]
        summary["cpu_utilisation"] = tasks["utilisation"]
        summary["claims"] = tasks["claims"]
    told = commands(scenario, run_dir / INPUTS_FILE, robot)
    goals = [{"t_s": t_s, **values} for t_s, kind, values in told if kind == "goal" and t_s <= end_s]
    if goals:
        summary["goals"] = goals
    command = last_command(told, end_s)
    reference = None
    if command and command[0] == "goal" and gt is not None:
        goal = command[1]
        summary["goal"] = goal
        summary["position_error_m"] = math.hypot(gt["x_m"] - goal["x_m"], gt["y_m"] - goal["y_m"])
        # the heading's error modulo a turn: a robot at -3.2 rad has a goal of +3.0 rad 0.08 rad away
        summary["orientation_error_rad"] = abs(math.remainder(gt["theta_rad"] - goal["theta_rad"], 2 * math.pi))
    elif command and command[0] == "trajectory" and t0 is not None:
        reference = (command[1], t0)
        transient = float(scenario.get("report", {}).get("transient_s", DEFAULT_TRANSIENT_S))
        summary["trajectory"] = command[1]
        summary["tracking"] = tracking_errors(iter_csv(files / run_files.GROUND_TRUTH), command[1], t0, transient)
    return RobotRun(summary, end_s, files, told, reference)


def _hub_stat(run_dir: Path, key: str) -> Any:
    stats_path = run_dir / run_files.HUB_STATS
    return json.loads(stats_path.read_text()).get(key) if stats_path.exists() else None


def ended_by(run_dir: Path) -> str | None:
    return _hub_stat(run_dir, "ended_by")


def end_s(run_dir: Path, truth_end_s: float) -> float:
    """The virtual instant the run ended at, as the hub wrote it (what a replay runs to),
    else the last ground-truth instant."""
    hub_end = _hub_stat(run_dir, "t_virtual_s")
    return hub_end if isinstance(hub_end, (int, float)) and not isinstance(hub_end, bool) else truth_end_s


def summarise(run_dir: Path, plot: bool = True, on_plot: Callable[[str], None] | None = None,
              plots_later: bool = False, recording: Callable[[], None] | None = None) -> dict[str, Any]:
    """The run's summary from its files; ``plot`` also draws its figures into ``run_dir``,
    first telling ``on_plot`` (matplotlib takes seconds, which a user should not take
    for a hang); ``plots_later`` names the figures without drawing them, for
    ``axebot/plot_cli.py`` to draw once the user has the summary; ``recording()``, when
    given, returns once ``run.mcap`` being written meanwhile is whole. A fleet's summary
    has a part per robot (``axebot/fleet_report.py``)."""
    scenario = json.loads((run_dir / run_files.SCENARIO).read_text())
    if robot_count(scenario) > 1:
        from axebot.fleet_report import summarise_fleet
        return summarise_fleet(run_dir, scenario, plot and not plots_later, on_plot, plots_later, recording)
    run = robot_run(run_dir, scenario)
    summary: dict[str, Any] = {"run_dir": str(run_dir), "scenario": scenario.get("name"),
                               "ended_by": ended_by(run_dir), "t_virtual_s": end_s(run_dir, run.end_s),
                               **run.summary}
    if run.has_truth and plots_later:
        summary["plots"] = [str(p) for p in plot_files(run_dir, run.reference)]
        summary["plots_drawn_later"] = True
    elif run.has_truth and plot:
        if on_plot is not None:
            on_plot(f"axebot: plotting the run into {run_dir} ...")
        summary["plots"] = [str(p) for p in plot_run(run_dir, scenario, *run.plotted(), run.told, run.reference)]
    if recording is not None:
        recording()
    if (run_dir / run_files.RECORDING).exists():
        summary["recording"] = str(run_dir / run_files.RECORDING)
    summary = rounded(summary)
    summary["text"] = _text(summary)
    return summary


def _fmt(p: dict[str, float]) -> str:
    return f"x={p['x_m']:+.4f} m  y={p['y_m']:+.4f} m  theta={p['theta_rad']:+.4f} rad"


def _text(s: dict[str, Any]) -> str:
    return "\n".join([headline(s), *robot_lines(s, "  "), *file_lines(s)])


def headline(s: dict[str, Any]) -> str:
    how = "stopped" if s.get("ended_by") == "stopped" else "finished"
    return f"axebot: run {how} at t={s['t_virtual_s']:.3f} s ({s['scenario']}), {s['run_dir']}"


def robot_lines(s: dict[str, Any], indent: str) -> list[str]:
    """One robot's lines of the text: poses, goals, errors, its task table."""
    lines = []
    for label, key in (("ground truth", "ground_truth"), ("odometry", "odometry")):
        if s.get(key):
            lines.append(f"{indent}{label:<13} {_fmt(s[key])}")
    goals = s.get("goals", [])
    for goal in goals[:GOALS_SHOWN]:
        lines.append(f"{indent}goal          {_fmt(goal)}  from t={goal['t_s']:.3f} s")
    if len(goals) > GOALS_SHOWN:
        lines.append(f"{indent}              and {len(goals) - GOALS_SHOWN} goals more, the last {_fmt(goals[-1])} "
                     f"from t={goals[-1]['t_s']:.3f} s (every one in the JSON summary)")
    if "position_error_m" in s:
        lines.append(f"{indent}final error   position {s['position_error_m'] * 100:.2f} cm, "
                     f"orientation {s['orientation_error_rad']:.4f} rad (against the ground truth)")
    if s.get("tracking"):
        t = s["tracking"]
        lines.append(f"{indent}tracking      RMS {t['rms_m'] * 100:.2f} cm, max {t['max_m'] * 100:.2f} cm "
                     f"after the first {t['after_s']:g} s (ground truth against p(t))")
    if s.get("tasks"):
        lines.append(f"{indent}task           releases  worst response  RTA bound  deadline misses")
        for name, t in s["tasks"].items():
            rta = "-" if t["rta_us"] is None else f"{t['rta_us'] / 1000:.2f} ms"
            worst = "-" if t["response_us"]["max"] is None else f"{t['response_us']['max'] / 1000:.2f} ms"
            lines.append(f"{indent}{name:<14} {t['releases']:>8}  {worst:>14}  {rta:>9}  {t['deadline_misses']:>15}")
        lines.append(f"{indent}CPU load      {s['cpu_utilisation'] * 100:.1f} %")
    return lines


def file_lines(s: dict[str, Any]) -> list[str]:
    later = "  (being drawn)" if s.get("plots_drawn_later") else ""
    lines = [f"  plot          {plot}{later}" for plot in s.get("plots", [])]
    if s.get("recording"):
        lines.append(f"  recording     {s['recording']}  (Foxglove or Lichtblick, see docs/viewing.md)")
    return lines


GOAL_COLOURS = ("tab:red", "tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan")
GOALS_SHOWN = 8             # goals drawn and listed one by one; a longer mission's others as one


def pose_figure(scenario: dict[str, Any], truth: list[dict[str, float]], telemetry: list[dict[str, float]],
                told: list[tuple[float, str, dict[str, Any]]], reference: tuple[dict[str, Any], int] | None):
    """x, y, theta against virtual time (cf. the paper's Fig. 7), each goal drawn from the
    instant it was given to the next command, so a run with several goals shows them all."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t_truth = [r["t_ns"] / 1e9 for r in truth]
    t_odo = [r["t_ns"] / 1e9 for r in telemetry]
    t_end = t_truth[-1]
    ref_series = None
    if reference is not None:
        traj, t0 = reference
        ref_series = [circle_point(traj, (r["t_ns"] - t0) / 1e9) if r["t_ns"] >= t0 else None for r in truth]
    fig, axes = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
    for i, (ax, key, okey, label) in enumerate(zip(axes, POSE_KEYS, ODO_KEYS, ("x [m]", "y [m]", "theta [rad]"))):
        if ref_series is not None:
            ax.plot([t for t, p in zip(t_truth, ref_series) if p], [p[i] for p in ref_series if p],
                    color="grey", lw=1, ls=":", label="reference p(t)")
        ax.plot(t_truth, [r[key] for r in truth], label="ground truth (plant)")
        if telemetry:
            ax.plot(t_odo, [r[okey] for r in telemetry], "--", label="odometry (PSoC via CAN/Ethernet)")
        spans = _goal_spans(told, t_end)
        for k, (t_s, until, goal) in enumerate(spans[:GOALS_SHOWN]):
            ax.hlines(goal[key], t_s, until, colors=GOAL_COLOURS[k % len(GOAL_COLOURS)], lw=1, ls=":",
                      label=f"goal {k + 1} at t={t_s:g} s")
        rest = spans[GOALS_SHOWN:]
        if rest:     # one artist and one legend line for the others, however many a mission has
            ax.hlines([g[key] for _, _, g in rest], [t for t, _, _ in rest], [u for _, u, _ in rest],
                      colors="grey", lw=1, ls=":", label=f"goals {GOALS_SHOWN + 1} to {len(spans)}")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("virtual time [s]")
    fig.suptitle(scenario_title(scenario), wrap=True)
    fig.tight_layout()
    return fig


def _goal_spans(told: list[tuple[float, str, dict[str, Any]]], t_end: float) -> list[tuple[float, float, dict]]:
    """``(from_s, to_s, goal)`` for each goal given before ``t_end``: until the next command."""
    spans = []
    for k, (t_s, kind, values) in enumerate(told):
        if kind == "goal" and t_s <= t_end:
            spans.append((t_s, told[k + 1][0] if k + 1 < len(told) else t_end, values))
    return [(t_s, min(until, t_end), goal) for t_s, until, goal in spans]


def plot_files(run_dir: Path, reference: tuple[dict[str, Any], int] | None) -> list[Path]:
    """The figures :func:`plot_run` draws: x, y, theta always, the path in the plane for a circle."""
    return [run_dir / "pose.png", *([run_dir / "path.png"] if reference is not None else [])]


def save_figure(fig, path: Path, title: str, **options: Any) -> None:
    """``path`` appears only once whole: a viewer or a test waiting for it never reads half a PNG."""
    partial = path.with_name(path.name + ".partial")
    fig.savefig(partial, format="png", dpi=110, metadata={"Title": title}, **options)
    partial.replace(path)


def path_figure(title: str, truth: list[dict[str, float]], telemetry: list[dict[str, float]],
                reference: tuple[dict[str, Any], int]):
    """The path from above against the reference circle; the legend below the axes, off
    the path (a circle fills its square axes, so no corner of them is free)."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 6.6))
    traj = reference[0]
    a = [2 * math.pi * k / 360 for k in range(361)]
    ax.plot([traj["radius_m"] * math.cos(v) for v in a], [traj["radius_m"] * math.sin(v) for v in a],
            color="grey", ls=":", label="reference circle")
    ax.plot([r["x_m"] for r in truth], [r["y_m"] for r in truth], label="ground truth (plant)")
    if telemetry:
        ax.plot([r["odom_x_m"] for r in telemetry], [r["odom_y_m"] for r in telemetry], "--", label="odometry")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=3, fontsize=8, frameon=False)
    ax.set_title(f"{title}\nreference: {traj['radius_m']:g} m circle at {traj['omega_radps']:g} rad/s",
                 wrap=True)
    fig.tight_layout()
    return fig


def plot_run(run_dir: Path, scenario: dict[str, Any], truth: list[dict[str, float]],
             telemetry: list[dict[str, float]], told: list[tuple[float, str, dict[str, Any]]],
             reference: tuple[dict[str, Any], int] | None) -> list[Path]:
    import matplotlib.pyplot as plt

    title = scenario_title(scenario)
    fig = pose_figure(scenario, truth, telemetry, told, reference)
    outputs = plot_files(run_dir, reference)
    save_figure(fig, outputs[0], title)
    plt.close(fig)
    if reference is not None:
        fig = path_figure(title, truth, telemetry, reference)
        save_figure(fig, outputs[1], title, bbox_inches="tight")
        plt.close(fig)
    return outputs
