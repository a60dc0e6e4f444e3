"""The paper's figures from a finished reproduction: 2, 4, 5, 6, A1 and A2, as PNG files.

Figures 4 and 5 plot direction, north time and collision avoidance against the
bias, with the supervised benchmark as a dashed line and the paper's published
points as red crosses where it gives numbers.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from selfnav.evaluation.rollout import Trajectory
from selfnav.reproduce.paper import paper_row
from selfnav.reproduce.plan import Plan
from selfnav.reproduce.runner import StepCache
from selfnav.reproduce.step_kinds import MODEL_DIR, TRAJECTORY_FILE, world_for
from selfnav.viz.plots import (
    arena_figure,
    draw_arena,
    draw_path,
    new_figure,
    plot_curves,
    save_png,
    scan_figure,
)

FIGURES = {
    "fig2": "fig2_images.png",
    "fig4": "fig4_training_bias.png",
    "fig5": "fig5_output_bias.png",
    "fig6": "fig6_trajectories.png",
    "figA1": "figA1_arena.png",
    "figA2": "figA2_training.png",
}
_METRICS = (
    ("direction", "direction", "tab:blue", "o-"),
    ("north_time", "north time", "tab:green", "s-"),
    ("collision_avoidance", "collision avoidance", "tab:orange", "^-"),
)


def fig2_images(plan: Plan, path: Path) -> Path:
    """A scan at the initial start zone beside its 1x67 and 2x67 images."""
    from selfnav.sim.simulator import Simulator

    world = world_for(plan.profile.world_seed)
    sim = Simulator(world, seed=0)
    fig = scan_figure(world, sim.pose, sim.scan(), sim.bearing_deg)
    fig.suptitle("Figure 2: a lidar scan and its images (initial start zone)", fontsize=10)
    return save_png(fig, path)


def fig_a1_arena(plan: Plan, path: Path) -> Path:
    fig = arena_figure(world_for(plan.profile.world_seed), tiles=True)
    return save_png(fig, path)


def fig_a2_training(plan: Plan, cache: StepCache, path: Path) -> Path:
    """Training curves of the 30 % training-bias network (the nearest bias if not run)."""
    from selfnav.model.training import read_curves_csv

    biases = [r for r in plan.rows if r.experiment == "training_bias" and r.models]
    unsup = [r for r in biases if r.settings.get("training_set") == "biased"]
    row = min(unsup or biases, key=lambda r: abs(r.settings.get("bias_percent", 30) - 30))
    model = cache.path(row.models[0]) / MODEL_DIR
    curves = read_curves_csv(model / "curves.csv")
    return plot_curves(curves, path, title=f"Figure A2: training progress, {row.label}")


def _sweep_figure(
    results: dict[str, Any],
    experiment: str,
    key: str,
    scale: float,
    xlabel: str,
    benchmark_id: str,
    title: str,
    path: Path,
) -> Path:
    rows = [r for r in results["rows"] if r["experiment"] == experiment and key in r["settings"]]
    rows.sort(key=lambda r: r["settings"][key])
    xs = np.array([r["settings"][key] * scale for r in rows])
    bench = next((r for r in results["rows"] if r["id"] == benchmark_id), None)
    fig = new_figure((7.5, 4.5))
    ax = fig.add_subplot()
    for metric, label, colour, style in _METRICS:
        mean = np.array([100 * r[metric]["mean"] for r in rows])
        std = np.array([100 * r[metric]["std"] for r in rows])
        ax.errorbar(xs, mean, yerr=std, fmt=style, color=colour, ms=4, capsize=2, label=label)
        if bench is not None:
            ax.axhline(
                100 * bench[metric]["mean"],
                color=colour,
                ls="--",
                lw=0.9,
                label=f"{label}, {bench['label']}",
            )
    first = True
    for r in rows:
        p = paper_row(r["id"])
        if p is None:
            continue
        for value in (p.direction, p.collision_avoidance):
            if value is not None:
                ax.plot(
                    r["settings"][key] * scale,
                    100 * value,
                    "x",
                    color="red",
                    ms=9,
                    mew=2,
                    label="paper" if first else None,
                )
                first = False
    ax.set_xlabel(xlabel)
    ax.set_ylabel("%")
    ax.set_ylim(min(-5.0, ax.get_ylim()[0]), 102)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=3)
    ax.set_title(title, fontsize=10)
    return save_png(fig, path)


def fig4_training_bias(results: dict[str, Any], path: Path) -> Path:
    return _sweep_figure(
        results,
        "training_bias",
        "bias_percent",
        1.0,
        "training bias (%)",
        "supervised/2x67",
        "Figure 4: biased training data (2x67)",
        path,
    )


def fig5_output_bias(results: dict[str, Any], path: Path) -> Path:
    return _sweep_figure(
        results,
        "output_bias",
        "output_bias",
        1.0,
        "output bias x",
        "supervised/1x67",
        "Figure 5: biased output (1x67)",
        path,
    )


def fig6_trajectories(plan: Plan, cache: StepCache, path: Path) -> Path:
    """Seed 0's path on the training world: both approaches, supervised, expert.

    One seed per panel: over 9,999 decisions more than one path hides the arena.
    """
    world = world_for(plan.profile.world_seed)
    wanted = ["training_bias/30", "output_bias/0.1", "supervised/2x67", "baseline/expert"]
    rows = [r for r in (plan.row(i) for i in wanted) if r is not None] or plan.rows[:4]
    fig = new_figure((3.0 * len(rows), 12))
    for i, row in enumerate(rows):
        ax = fig.add_subplot(1, len(rows), i + 1)
        draw_arena(ax, world)
        runs = [s for s in row.evaluations if s.config["world"] == 0]
        colours = ("tab:blue", "tab:red", "tab:green", "tab:purple", "tab:orange")
        for k, step in enumerate(runs[:1]):
            traj = Trajectory.load(cache.path(step) / TRAJECTORY_FILE)
            draw_path(
                ax, traj.path_pieces(), colours[k % len(colours)], f"seed {step.config['seed']}"
            )
        ax.set_title(row.label, fontsize=8)
        ax.legend(loc="upper right", fontsize=6)
        if i:
            ax.set_ylabel("")
    fig.suptitle(f"Figure 6: trajectories, {plan.profile.decisions} decisions", fontsize=10)
    return save_png(fig, path, dpi=110)


def write_figures(plan: Plan, cache: StepCache, results: dict[str, Any], out: Path) -> dict:
    """Every figure into ``out``; returns ``{figure: path}``."""
    return {
        "fig2": fig2_images(plan, out / FIGURES["fig2"]),
        "fig4": fig4_training_bias(results, out / FIGURES["fig4"]),
        "fig5": fig5_output_bias(results, out / FIGURES["fig5"]),
        "fig6": fig6_trajectories(plan, cache, out / FIGURES["fig6"]),
        "figA1": fig_a1_arena(plan, out / FIGURES["figA1"]),
        "figA2": fig_a2_training(plan, cache, out / FIGURES["figA2"]),
    }
