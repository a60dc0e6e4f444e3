"""``rounds.png``: success and direction of each self-training round, on its validation world."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from selfnav.viz.plots import new_figure, save_png


def plot_rounds(report: dict[str, Any], path: str | Path) -> Path:
    """Success, direction and collision avoidance (mean, error bar: std over seeds) by round."""
    rounds = report["rounds"]
    x = [r["round"] for r in rounds]
    fig = new_figure((6, 3.5))
    ax = fig.subplots()
    for key, label, colour in (
        ("success_rate", "traverse success", "tab:green"),
        ("direction", "direction", "tab:blue"),
        ("collision_avoidance", "collision avoidance", "tab:grey"),
    ):
        mean = [100 * (r["evaluation"][key]["mean"] or 0.0) for r in rounds]
        std = [100 * (r["evaluation"][key]["std"] or 0.0) for r in rounds]
        ax.errorbar(x, mean, yerr=std, marker="o", capsize=3, label=label, color=colour)
    ax.set_xticks(x)
    ax.set_xlabel("round (0: random walk; k: states the round k-1 network visited)")
    ax.set_ylabel("%")
    ax.set_ylim(0, 101)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    world = rounds[-1]["evaluation"].get("world_id", "")
    ax.set_title(f"self-training rounds, validation world {world}", fontsize=9)
    return save_png(fig, path)
