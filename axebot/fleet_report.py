"""After a fleet's run: each robot's summary, how near the robots came, the arena plot.

The part of ``axebot/report.py`` for ``[fleet] robots`` > 1. Each robot is summarised as a
one-robot run is (``report.robot_run``), from the files in its own directory against its
own goals (its mission steps, the CLI's goals for it); the fleet adds

- the smallest gap between two robots' rims over the run, from the ground truth (every
  10 ms, all robots at the same instants): centre distance less twice ``rim_radius``;
- the robot–robot contacts the plant counted (``fleet.json``, ``plant/participant.py``):
  a touch can start and end between two ground-truth rows, so the rows alone cannot
  count them; ``touching_rows`` (rows with a gap <= 0) is only what the rows show;
- the instant from which each robot stayed within ``GOAL_TOLERANCE_M`` of its last goal.

``path.png`` of a fleet is the arena seen from above (as a one-robot trajectory's is): every robot's path, start and goal.
"""

from __future__ import annotations

import json
import math
from itertools import combinations
from pathlib import Path
from typing import Any, Callable

from axebot.palette import robot_colour
from axebot.report import (RobotRun, end_s, ended_by, file_lines, headline, robot_lines, robot_run,
                           save_figure, scenario_title)
from network.fleet import robot_count, robot_dir
from network.rounding import rounded
from network.scenario import section
from plant import params as plant_params
from plant.participant import FLEET_FILE
from network import run_files

GOAL_TOLERANCE_M = 0.05
FLEET_PLOT = "path.png"         # the arena from above
VIEW_MARGIN_M = 0.6
WALL_MARGIN_M = 0.1


def summarise_fleet(run_dir: Path, scenario: dict[str, Any], plot: bool,
                    on_plot: Callable[[str], None] | None, plots_later: bool = False,
                    recording: Callable[[], None] | None = None) -> dict[str, Any]:
    """``report.summarise`` of a fleet's run (see the module doc)."""
    n = robot_count(scenario)
    runs = [robot_run(run_dir, scenario, k) for k in range(1, n + 1)]
    radius = _rim_radius(scenario)
    contacts = recorded_contacts(run_dir, n)
    robots = []
    for k, run in enumerate(runs, 1):
        part = {"robot": k, "dir": str(robot_dir(run_dir, k)), **run.summary}
        if "goal" in part:
            part["goal_reached_s"] = reached_s(run, GOAL_TOLERANCE_M)
        part["robot_contacts"] = None if contacts is None else contacts[k - 1]
        robots.append(part)
    gap, gap_t_ns, pair = closest_rims([run.truth for run in runs], radius)
    fleet = {"robots": n, "rim_radius_m": radius, "min_rim_gap_m": gap,
             "min_rim_gap_t_s": None if gap_t_ns is None else gap_t_ns / 1e9,
             "min_rim_gap_between": pair,
             # each contact counts once for both robots of the pair (World.robot_contacts)
             "robot_contacts": None if contacts is None else sum(contacts) // 2,
             "touching_rows": touching_rows([run.truth for run in runs], radius),
             "goal_tolerance_m": GOAL_TOLERANCE_M}
    summary: dict[str, Any] = {"run_dir": str(run_dir), "scenario": scenario.get("name"),
                               "ended_by": ended_by(run_dir), "t_virtual_s": end_s(run_dir, runs[0].end_s),
                               "fleet": fleet, "robots": robots}
    if runs[0].truth and plots_later:
        summary["plots"] = [str(run_dir / FLEET_PLOT)]
        summary["plots_drawn_later"] = True
    elif runs[0].truth and plot:
        if on_plot is not None:
            on_plot(f"axebot: plotting the run into {run_dir} ...")
        summary["plots"] = [str(plot_fleet(run_dir, scenario, runs, radius))]
    if recording is not None:
        recording()
    if (run_dir / run_files.RECORDING).exists():
        summary["recording"] = str(run_dir / run_files.RECORDING)
    summary = rounded(summary)
    summary["text"] = fleet_text(summary)
    return summary


def _rim_radius(scenario: dict[str, Any]) -> float | None:
    """The robots' rim radius, from the AxeBot plant's ``[plant]`` tables; None for a world
    without them (another network's), whose summary then has no rim gaps or walls."""
    return plant_params.read(section(scenario, "plant")).body.rim_radius if "plant" in scenario else None


def _walls(scenario: dict[str, Any]) -> list[list[tuple[float, float]]]:
    if "plant" not in scenario:
        return []
    return [[tuple(p) for p in polygon] for polygon in plant_params.read(section(scenario, "plant")).arena.walls]


def recorded_contacts(run_dir: Path, n: int) -> list[int] | None:
    """Each robot's ``robot_contacts`` from the plant's ``fleet.json``; None without one."""
    try:
        record = json.loads((run_dir / FLEET_FILE).read_text())
        by_robot = {r["robot"]: int(r["robot_contacts"]) for r in record["robots"]}
        return [by_robot[k] for k in range(1, n + 1)]
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _rows_at_once(truths: list[list[dict[str, float]]]):
    """Every robot's ground-truth row of each instant (the plant writes them together)."""
    for rows in zip(*truths):
        if len({r["t_ns"] for r in rows}) != 1:
            raise ValueError("the robots' ground_truth.csv rows are not at the same instants")
        yield rows


def _gaps(rows: tuple[dict[str, float], ...], radius: float):
    for (i, a), (j, b) in combinations(enumerate(rows, 1), 2):
        yield math.hypot(b["x_m"] - a["x_m"], b["y_m"] - a["y_m"]) - 2.0 * radius, (i, j)


def closest_rims(truths: list[list[dict[str, float]]],
                 radius: float | None) -> tuple[float | None, int | None, list[int] | None]:
    """``(gap_m, t_ns, [i, j])``: the smallest rim gap of any two robots over the rows, the
    first instant it was reached and the pair; Nones without rows or without a radius."""
    best: tuple[float | None, int | None, list[int] | None] = (None, None, None)
    if radius is None:
        return best
    for rows in _rows_at_once(truths):
        for gap, pair in _gaps(rows, radius):
            if best[0] is None or gap < best[0]:
                best = (gap, int(rows[0]["t_ns"]), list(pair))
    return best


def touching_rows(truths: list[list[dict[str, float]]], radius: float | None) -> int | None:
    """Ground-truth instants at which some two rims touch or overlap (gap <= 0); None
    without a radius."""
    if radius is None:
        return None
    return sum(any(gap <= 0.0 for gap, _ in _gaps(rows, radius)) for rows in _rows_at_once(truths))


def reached_s(run: RobotRun, tolerance_m: float) -> float | None:
    """The first instant, after the last goal was given, from which the ground truth stayed
    within ``tolerance_m`` of that goal to the end of the run; None if it ended outside."""
    t_given, _, goal = [c for c in run.told if c[0] <= run.end_s][-1]
    since = None
    for row in run.truth:
        if row["t_ns"] / 1e9 < t_given:
            continue
        if math.hypot(row["x_m"] - goal["x_m"], row["y_m"] - goal["y_m"]) <= tolerance_m:
            since = row["t_ns"] if since is None else since
        else:
            since = None
    return None if since is None else since / 1e9


def fleet_text(s: dict[str, Any]) -> str:
    f = s["fleet"]
    lines = [headline(s)]
    if f["min_rim_gap_m"] is not None:
        i, j = f["min_rim_gap_between"]
        lines.append(f"  fleet         {f['robots']} robots, {gap_words(f['min_rim_gap_m'])} "
                     f"(robots {i} and {j} at t={f['min_rim_gap_t_s']:.3f} s)")
    contacts = ("robot-robot contacts not recorded (no fleet.json)" if f["robot_contacts"] is None
                else f"{f['robot_contacts']} robot-robot contacts (the plant's count)")
    lines.append(f"  contacts      {contacts}")
    for r in s["robots"]:
        lines.append(f"  robot {r['robot']:<7} {r['dir']}")
        lines.extend(robot_lines(r, "    "))
        if "goal_reached_s" in r:
            reached = ("not within {:g} cm of its goal at the end" if r["goal_reached_s"] is None else
                       "within {:g} cm of its goal from t=" + f"{r['goal_reached_s']:.3f} s")
            lines.append(f"    reached       {reached.format(f['goal_tolerance_m'] * 100)}")
    lines.extend(file_lines(s))
    return "\n".join(lines)


def gap_words(gap_m: float) -> str:
    return f"closest rims {gap_m * 100:.2f} cm apart" if gap_m > 0.0 else "rims touched"


def plot_fleet(run_dir: Path, scenario: dict[str, Any], runs: list[RobotRun], radius: float | None) -> Path:
    import matplotlib.pyplot as plt

    fig = arena_figure(scenario, runs, radius)
    output = run_dir / FLEET_PLOT
    save_figure(fig, output, scenario_title(scenario), bbox_inches="tight")
    plt.close(fig)
    return output


def arena_figure(scenario: dict[str, Any], runs: list[RobotRun], radius: float | None):
    """The arena from above: walls, each robot's ground-truth path (its odometry dashed),
    its start (a circle) and its goals (stars), and the rims where two came closest."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle

    fig, ax = plt.subplots(figsize=(7, 7))
    walls = _walls(scenario)
    for points in walls:
        closed = points + points[:1] if len(points) > 2 else points
        ax.plot([p[0] for p in closed], [p[1] for p in closed], color="0.3", lw=2)
    seen: list[tuple[float, float]] = []
    for k, run in enumerate(runs, 1):
        colour = robot_colour(k)
        if not run.truth:
            continue
        ax.plot([r["x_m"] for r in run.truth], [r["y_m"] for r in run.truth], color=colour, label=f"robot {k}")
        if run.telemetry:
            ax.plot([r["odom_x_m"] for r in run.telemetry], [r["odom_y_m"] for r in run.telemetry], "--",
                    color=colour, lw=0.8, alpha=0.7)
        # a start ring wider than a goal star: in a swap one robot's goal is another's start
        ax.plot(run.truth[0]["x_m"], run.truth[0]["y_m"], "o", color=colour, ms=16, mfc="none", mew=2, zorder=3)
        for t_s, kind, values in run.told:
            if kind == "goal" and t_s <= run.end_s:
                ax.plot(values["x_m"], values["y_m"], "*", color=colour, ms=10, mec="black", mew=0.5, zorder=4)
                seen.append((values["x_m"], values["y_m"]))
        seen += [(r["x_m"], r["y_m"]) for r in run.truth]
    gap, t_ns, _ = closest_rims([run.truth for run in runs], radius)
    if t_ns is not None:
        for k, run in enumerate(runs, 1):
            row = next(r for r in run.truth if r["t_ns"] == t_ns)
            ax.add_patch(Circle((row["x_m"], row["y_m"]), radius, fill=False, ls=":",
                                color=robot_colour(k)))
    handles, _ = ax.get_legend_handles_labels()
    handles += [Line2D([], [], color="black", ls="--", lw=0.8, label="odometry (NetPC, world frame)"),
                Line2D([], [], color="black", marker="o", ls="", mfc="none", mew=2, label="start"),
                Line2D([], [], color="black", marker="*", ls="", ms=12, label="goal")]
    if t_ns is not None:
        handles.append(Line2D([], [], color="black", ls=":",
                              label=f"rims at t={t_ns / 1e9:.2f} s: {gap_words(gap)}"))
    ax.legend(handles=handles, loc="best", fontsize=8)
    _frame(ax, seen, [p for points in walls for p in points])
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.3)
    ax.set_title(scenario_title(scenario), wrap=True)
    fig.tight_layout()
    return fig


def _frame(ax, seen: list[tuple[float, float]], wall_points: list[tuple[float, float]]) -> None:
    """Show where the robots went, VIEW_MARGIN_M around it, no further than the walls: the
    paths of a swap are small in a 6 m arena."""
    if not seen:
        return
    for axis, limit in ((0, ax.set_xlim), (1, ax.set_ylim)):
        low = min(p[axis] for p in seen) - VIEW_MARGIN_M
        high = max(p[axis] for p in seen) + VIEW_MARGIN_M
        if wall_points:
            low = max(low, min(p[axis] for p in wall_points) - WALL_MARGIN_M)
            high = min(high, max(p[axis] for p in wall_points) + WALL_MARGIN_M)
        limit(low, high)
