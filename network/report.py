"""After a run: the errors against the ground truth and the Fig. 7-style plot.

Works from the files the run wrote (``ground_truth.csv``, ``telemetry.csv``,
``scenario.json``), so it needs no process and gives the same answer every time.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

POSE_KEYS = ("x_m", "y_m", "theta_rad")


def read_csv(path: Path) -> list[dict[str, float]]:
    with open(path, newline="") as src:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(src)]


def last_goal(scenario: dict[str, Any], inputs_path: Path) -> tuple[float, float, float] | None:
    """The last goal the NetPC sent: from the mission, then from the CLI inputs."""
    goal = None
    mission = scenario.get("mission", [])
    if mission:
        goal = tuple(mission[-1]["goal"])
    if inputs_path.exists():
        for line in inputs_path.read_text().splitlines():
            goal = tuple(json.loads(line)["goal"])
    return goal


def summarise(run_dir: Path) -> dict[str, Any]:
    scenario = json.loads((run_dir / "scenario.json").read_text())
    truth = read_csv(run_dir / "ground_truth.csv")
    telemetry = read_csv(run_dir / "telemetry.csv")
    gt = {k: truth[-1][k] for k in POSE_KEYS} if truth else None
    odo = ({"x_m": telemetry[-1]["odom_x_m"], "y_m": telemetry[-1]["odom_y_m"],
            "theta_rad": telemetry[-1]["odom_theta_rad"]} if telemetry else None)
    summary: dict[str, Any] = {"run_dir": str(run_dir), "scenario": scenario.get("name"),
                               "t_virtual_s": truth[-1]["t_ns"] / 1e9 if truth else 0.0,
                               "ground_truth": gt, "odometry": odo}
    goal = last_goal(scenario, run_dir / "inputs.jsonl")
    if goal is not None and gt is not None:
        summary["goal"] = dict(zip(POSE_KEYS, goal))
        summary["position_error_m"] = math.hypot(gt["x_m"] - goal[0], gt["y_m"] - goal[1])
        summary["orientation_error_rad"] = abs(gt["theta_rad"] - goal[2])
    if truth:
        summary["plot"] = str(plot_pose(run_dir, truth, telemetry, goal))
    summary["text"] = _text(summary)
    return summary


def _text(s: dict[str, Any]) -> str:
    lines = [f"axebot: run finished at t={s['t_virtual_s']:.3f} s ({s['scenario']}), {s['run_dir']}"]
    for label, key in (("ground truth", "ground_truth"), ("odometry", "odometry")):
        p = s.get(key)
        if p:
            lines.append(f"  {label:<13} x={p['x_m']:+.4f} m  y={p['y_m']:+.4f} m  theta={p['theta_rad']:+.4f} rad")
    if "goal" in s:
        g = s["goal"]
        lines.append(f"  goal          x={g['x_m']:+.4f} m  y={g['y_m']:+.4f} m  theta={g['theta_rad']:+.4f} rad")
        lines.append(f"  final error   position {s['position_error_m'] * 100:.2f} cm, "
                     f"orientation {s['orientation_error_rad']:.4f} rad (against the ground truth)")
    if "plot" in s:
        lines.append(f"  plot          {s['plot']}")
    return "\n".join(lines)


def plot_pose(run_dir: Path, truth: list[dict[str, float]], telemetry: list[dict[str, float]],
              goal: tuple[float, float, float] | None) -> Path:
    """x, y and theta against time (paper Fig. 7): ground truth, odometry, goal."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
    t_truth = [r["t_ns"] / 1e9 for r in truth]
    t_odo = [r["t_ns"] / 1e9 for r in telemetry]
    for ax, key, odo_key, label in zip(axes, POSE_KEYS, ("odom_x_m", "odom_y_m", "odom_theta_rad"),
                                       ("x [m]", "y [m]", "theta [rad]")):
        ax.plot(t_truth, [r[key] for r in truth], label="ground truth (plant)")
        if telemetry:
            ax.plot(t_odo, [r[odo_key] for r in telemetry], "--", label="odometry (PSoC via CAN/Ethernet)")
        if goal is not None:
            ax.axhline(goal[POSE_KEYS.index(key)], color="grey", lw=0.8, ls=":", label="goal")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="lower right", fontsize=8)
    axes[-1].set_xlabel("virtual time [s]")
    fig.suptitle("AxeBot point stabilisation (cf. paper Fig. 7)")
    fig.tight_layout()
    out = run_dir / "pose.png"
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
