"""Step-response figure for ``axebot plant --plot``: motors above, body below (matplotlib, Agg)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from network.errors import UserError


def step_responses(trace: list[dict[str, Any]], path: str | Path, title: str = "") -> None:
    """Wheel speeds and currents, body velocities and the path, from state samples."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = [s["t_ns"] * 1e-9 for s in trace]
    fig, axes = plt.subplots(2, 2, figsize=(11, 7), constrained_layout=True)
    (ax_w, ax_i), (ax_b, ax_xy) = axes
    for k in (1, 2, 3):
        ax_w.plot(t, [s[f"wheel{k}_radps"] for s in trace], label=f"wheel {k}")
        ax_i.plot(t, [s[f"motor{k}_a"] for s in trace], label=f"motor {k}")
    ax_w.set(xlabel="t (s)", ylabel="wheel speed φ̇ (rad/s)", title="motors: wheel speed")
    ax_i.set(xlabel="t (s)", ylabel="current (A)", title="motors: armature current")
    ax_b.plot(t, [s["u_mps"] for s in trace], label="u (m/s)")
    ax_b.plot(t, [s["v_mps"] for s in trace], label="v (m/s)")
    ax_b.plot(t, [s["omega_radps"] for s in trace], label="ω (rad/s)")
    ax_b.set(xlabel="t (s)", title="body velocities (body frame)")
    ax_xy.plot([s["x_m"] for s in trace], [s["y_m"] for s in trace])
    ax_xy.set(xlabel="x (m)", ylabel="y (m)", title="path (world frame)")
    ax_xy.set_aspect("equal", adjustable="datalim")
    for ax in (ax_w, ax_i, ax_b):
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="small")
    ax_xy.grid(True, alpha=0.3)
    if title:
        fig.suptitle(title)
    try:
        fig.savefig(path)
    except (OSError, ValueError) as err:
        raise UserError(f"--plot {path}: cannot write the figure ({err})") from None
    finally:
        plt.close(fig)
