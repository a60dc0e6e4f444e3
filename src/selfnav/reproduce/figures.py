"""The paper's figures from a finished reproduction: 2, 4, 5, 6, A1 and A2, as PNG files.

Figures 4 and 5 plot direction, north time and collision avoidance against the
bias, with the supervised benchmark as a dashed line and the paper's published
points as red crosses where it gives numbers.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from selfnav.evaluation.rollout import Trajectory
from selfnav.reproduce.paper import paper_row
from selfnav.reproduce.plan import Plan, Row
from selfnav.reproduce.runner import Step, StepCache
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


def _a2_row(plan: Plan) -> Row:
    """Figure A2's row: the 30 % training-bias network (the nearest bias if not run)."""
    biases = [r for r in plan.rows if r.experiment == "training_bias" and r.models]
    unsup = [r for r in biases if r.settings.get("training_set") == "biased"]
    return min(unsup or biases, key=lambda r: abs(r.settings.get("bias_percent", 30) - 30))


def fig_a2_training(plan: Plan, cache: StepCache, path: Path) -> Path:
    """Training curves of the 30 % training-bias network (the nearest bias if not run)."""
    from selfnav.model.training import read_curves_csv

    row = _a2_row(plan)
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


def _fig6_panels(plan: Plan) -> list[tuple[Row, list[Step]]]:
    """Figure 6's rows, each with the run it draws (seed 0 on the training world)."""
    wanted = ["training_bias/30", "output_bias/0.1", "supervised/2x67", "baseline/expert"]
    rows = [r for r in (plan.row(i) for i in wanted) if r is not None] or plan.rows[:4]
    return [(r, [s for s in r.evaluations if s.config["world"] == 0][:1]) for r in rows]


def fig6_trajectories(plan: Plan, cache: StepCache, path: Path) -> Path:
    """Seed 0's path on the training world: both approaches, supervised, expert.

    One seed per panel: over 9,999 decisions more than one path hides the arena.
    """
    world = world_for(plan.profile.world_seed)
    panels = _fig6_panels(plan)
    fig = new_figure((3.0 * len(panels), 12))
    for i, (row, runs) in enumerate(panels):
        ax = fig.add_subplot(1, len(panels), i + 1)
        draw_arena(ax, world)
        colours = ("tab:blue", "tab:red", "tab:green", "tab:purple", "tab:orange")
        for k, step in enumerate(runs):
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


def _drawers(plan: Plan, cache: StepCache) -> dict[str, Callable[[Path], Path]]:
    """Each figure that needs no results, as a function of the path it goes to."""
    return {
        "fig2": lambda path: fig2_images(plan, path),
        "fig6": lambda path: fig6_trajectories(plan, cache, path),
        "figA1": lambda path: fig_a1_arena(plan, path),
        "figA2": lambda path: fig_a2_training(plan, cache, path),
    }


def write_figures(
    plan: Plan,
    cache: StepCache,
    results: dict[str, Any],
    out: Path,
    drawn: dict[str, Path] | None = None,
) -> dict:
    """Every figure into ``out`` but those already ``drawn`` (by :class:`EarlyFigures`);
    returns ``{figure: path}`` of all six."""
    late = {
        **_drawers(plan, cache),
        "fig4": lambda path: fig4_training_bias(results, path),
        "fig5": lambda path: fig5_output_bias(results, path),
    }
    files = dict(drawn or {})
    for name, draw in late.items():
        if name not in files:
            files[name] = draw(out / FIGURES[name])
    return {name: files[name] for name in FIGURES}


class EarlyFigures:
    """The figures that need no results, drawn in a thread while the steps run.

    Figures 2 and A1 need only the world, A2 one network's curves, 6 four runs'
    paths: drawn as soon as their steps are done (:meth:`step_done`), they run
    beside the workers instead of after the last step, when the main process
    would draw them with the other core idle. Figures 4 and 5 need every row's
    results and are left to :func:`write_figures`. One thread draws at a time
    (matplotlib is not thread-safe): the caller draws nothing before :meth:`finish`.
    """

    def __init__(self, plan: Plan, cache: StepCache, out: Path) -> None:
        draw = _drawers(plan, cache)
        needs: dict[str, set[str]] = {
            "fig2": set(),
            "figA1": set(),
            "figA2": {_a2_row(plan).models[0].key},
            "fig6": {s.key for _, runs in _fig6_panels(plan) for s in runs},
        }
        self._waits = [(name, steps, draw[name]) for name, steps in needs.items()]
        self._out = out
        self._done: set[str] = set()
        self._stopping = False
        self._ready = threading.Condition()
        self._error: BaseException | None = None
        self.files: dict[str, Path] = {}
        self._thread = threading.Thread(target=self._draw, name="selfnav-figures", daemon=True)
        self._thread.start()

    def step_done(self, step: Step) -> None:
        """``step`` is in the cache (ran or reused): the figures waiting on it may draw."""
        with self._ready:
            self._done.add(step.key)
            self._ready.notify()

    def finish(self) -> dict[str, Path]:
        """Stop waiting for steps and return what was drawn (the thread's error, if any)."""
        with self._ready:
            self._stopping = True
            self._ready.notify()
        self._thread.join()
        if self._error is not None:
            raise self._error
        return dict(self.files)

    def _draw(self) -> None:
        try:
            for name, needs, draw in self._waits:
                if not self._wait_for(needs):
                    return
                self.files[name] = draw(self._out / FIGURES[name])
        except BaseException as exc:  # re-raised by finish, in the caller's thread
            self._error = exc

    def _wait_for(self, needs: set[str]) -> bool:
        """Wait until every step of ``needs`` is done (``True``) or :meth:`finish` is called."""
        with self._ready:
            self._ready.wait_for(lambda: needs <= self._done or self._stopping)
            return needs <= self._done
