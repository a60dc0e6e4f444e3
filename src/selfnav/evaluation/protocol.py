"""The paper's evaluation protocol (SPEC section 9), over seeds and worlds.

Each run starts in the initial zone facing the goal, makes ``decisions`` moves
(9,999 in the paper: 10,000 positions) and resets to a random start zone on a
collision or at the goal end. A run's seed seeds the simulator (resets, sensor
noise) and, for seeded controllers such as ``random``, the controller; runs are
independent, so they can go to worker processes and give the same numbers.
Unseen worlds are the default arena generated with other seeds
(``UNSEEN_WORLD_SEED + k``), never the training world's, and one world of each
other layout kind asked for (:data:`selfnav.sim.layouts.KINDS`, seed
``UNSEEN_WORLD_SEED``). With ``turn_worlds`` every generated world is turned so
its far end lies along the goal bearing (a quarter turn for 90 degrees).

Beside the paper's figures every run reports success, SPL (with shortest paths
from :class:`selfnav.sim.shortest.ShortestPaths`, one per world and goal) and
collisions per km (:mod:`selfnav.evaluation.metrics`).
"""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from selfnav import atomic
from selfnav.controllers.base import Controller
from selfnav.controllers.registry import NEEDS_SIM, SEEDED, load_controller
from selfnav.evaluation.lockstep import BatchController, drive_together
from selfnav.evaluation.metrics import (
    HEADLINE,
    STANDARD,
    RunMetrics,
    bound_figures,
    direction_bound,
    run_metrics,
    summarise,
)
from selfnav.evaluation.rollout import START_MODES, Trajectory
from selfnav.pools import process_pool
from selfnav.sim import layouts as world_kinds
from selfnav.sim.arena_variants import turn_to_goal
from selfnav.sim.movers import scatter
from selfnav.sim.shortest import ShortestPaths
from selfnav.sim.simulator import Simulator
from selfnav.sim.world import World

EVALUATION_FORMAT = "selfnav-evaluation/1"
#: Unseen world k is ``World.generate(seed=UNSEEN_WORLD_SEED + k)``.
UNSEEN_WORLD_SEED = 1000
#: The paper's run length: 9,999 decisions, 10,000 positions.
PAPER_DECISIONS = 9999
#: Shortest-path fields already built in this process, by world id and goal bearing.
_SHORTEST: dict[tuple[str, float, float], ShortestPaths] = {}


def shortest_paths(world: World, bumper_radius_m: float, goal_bearing_deg: float) -> ShortestPaths:
    """The (cached) shortest-path field of a world for SPL: to its goal point if it has
    one (the world id covers the point), else to the goal end along the bearing. Movers
    do not count: the field is that of the static world, shared with and without them."""
    if world.movers:
        world = dataclasses.replace(world, movers=())
    key = (world.world_id, float(bumper_radius_m), float(goal_bearing_deg))
    if key not in _SHORTEST:
        if len(_SHORTEST) > 32:
            _SHORTEST.clear()
        _SHORTEST[key] = ShortestPaths(world, bumper_radius_m, goal_bearing_deg, goal=world.goal)
    return _SHORTEST[key]


@dataclass
class RunResult:
    """One seed's run on one world."""

    world_id: str
    seed: int
    metrics: RunMetrics
    trajectory: Trajectory
    seconds: float
    #: The world's direction bound for the run's starts (:func:`direction_bound`).
    direction_bound: float | None = None


def run_one(
    controller: str,
    options: dict[str, Any],
    world: World,
    seed: int,
    decisions: int = PAPER_DECISIONS,
    goal_bearing_deg: float = 0.0,
    progress: bool = False,
    start: str = "random",
    realism: str = "none",
    deskew: bool = False,
) -> RunResult:
    """One run of the protocol; builds its own simulator (with ``realism``, a profile
    name of :class:`selfnav.sim.realism.Realism`, its scans de-skewed with ``deskew``)
    and controller."""
    (result,) = run_together(
        controller, options, [world], [(0, seed)], decisions, goal_bearing_deg, progress,
        start, realism, deskew,
    )  # fmt: skip
    return result


def run_together(
    controller: str,
    options: dict[str, Any],
    worlds: list[World],
    runs: list[tuple[int, int]],
    decisions: int = PAPER_DECISIONS,
    goal_bearing_deg: float = 0.0,
    progress: bool = False,
    start: str = "random",
    realism: str = "none",
    deskew: bool = False,
) -> list[RunResult]:
    """Runs ``(world index, seed)`` of the protocol in lockstep
    (:func:`selfnav.evaluation.lockstep.drive_together`): each exactly what it gives
    alone, its own simulator seeded by its seed; a controller that decides in batches
    serves every run, any other is built once per run."""
    sims = [
        Simulator(
            worlds[w], seed=s, goal_bearing_deg=goal_bearing_deg, realism=realism, deskew=deskew
        )
        for w, s in runs
    ]
    key = controller.strip().lower()
    controllers: BatchController | list[Controller]
    if key in NEEDS_SIM or key in SEEDED:
        controllers = [
            _controller(controller, options, sim, s) for sim, (_, s) in zip(sims, runs, strict=True)
        ]
    else:
        shared = load_controller(controller, **options)
        controllers = (
            shared
            if isinstance(shared, BatchController)
            else [shared, *(load_controller(controller, **options) for _ in sims[1:])]
        )
    started = time.perf_counter()
    name = Path(controller).name
    desc = f"{name} seed {runs[0][1]}" if len(runs) == 1 else f"{name} x {len(runs)} runs"
    trajectories = drive_together(
        sims, controllers, decisions, start, key in NEEDS_SIM, progress, desc
    )
    seconds = (time.perf_counter() - started) / len(runs)  # the lockstep's time, shared
    results = []
    for (w, seed), sim, traj in zip(runs, sims, trajectories, strict=True):
        planner = shortest_paths(worlds[w], sim.robot.bumper_extent_m, goal_bearing_deg)
        metrics = run_metrics(traj, goal_bearing_deg, planner.length)
        bound = direction_bound(planner, worlds[w], sim.robot, start)
        results.append(RunResult(worlds[w].world_id, seed, metrics, traj, seconds, bound))
    return results


def _controller(controller: str, options: dict[str, Any], sim: Simulator, seed: int) -> Controller:
    """One run's own controller: with its simulator (the expert) or seed (random)."""
    opts = dict(options)
    key = controller.strip().lower()
    if key in NEEDS_SIM:
        opts["sim"] = sim
    if key in SEEDED:
        opts.setdefault("seed", seed)
    return load_controller(controller, **opts)


def _run_job(args: tuple) -> list[RunResult]:
    controller, options, world_dicts, runs, decisions, goal, start, realism, deskew = args
    worlds = [World.from_dict(w) for w in world_dicts]
    return run_together(
        controller, options, worlds, runs, decisions, goal, False, start, realism, deskew
    )


@dataclass
class Evaluation:
    """Runs of one controller; ``report()`` is what ``metrics.json`` holds."""

    controller: str
    options: dict[str, Any]
    decisions: int
    seeds: list[int]
    goal_bearing_deg: float
    world: World
    runs: list[RunResult]
    unseen: list[tuple[World, list[RunResult]]] = field(default_factory=list)
    seconds: float = 0.0
    start: str = "random"
    layouts: list[str] = field(default_factory=list)
    realism: str = "none"
    deskew: bool = False
    movers: int = 0

    def report(self) -> dict[str, Any]:
        """The figures as JSON: headline mean/std, totals, per-seed and unseen worlds."""
        out: dict[str, Any] = {
            "format": EVALUATION_FORMAT,
            "controller": self.controller,
            "options": {k: v for k, v in self.options.items() if _jsonable(v)},
            "decisions": self.decisions,
            "seeds": self.seeds,
            "goal_bearing_deg": self.goal_bearing_deg,
            "start": self.start,
            "world_id": self.world.world_id,
        }
        if self.realism != "none":  # absent for the perfect robot, as before realism existed
            out["realism"] = self.realism
        if self.deskew:
            out["deskew"] = True
        if self.movers:  # absent for static worlds, as before movers existed
            out["movers"] = self.movers
        if self.world.goal is not None:  # absent for a goal bearing, as before goal points
            g = self.world.goal
            out["goal"] = {"x": g.x, "y": g.y, "r": g.r}
        out.update(summarise([r.metrics for r in self.runs]))
        out.update(_bounds(self.runs))
        out["per_seed"] = [_per_run(r) for r in self.runs]
        if self.unseen:
            all_unseen = [r.metrics for _, runs in self.unseen for r in runs]
            out["unseen_worlds"] = {
                **summarise(all_unseen),
                **_bounds([r for _, runs in self.unseen for r in runs]),
                "worlds": [
                    {
                        "world_id": w.world_id,
                        "layout": kind,
                        **summarise([r.metrics for r in runs]),
                        **_bounds(runs),
                        "per_seed": [_per_run(r) for r in runs],
                    }
                    for (w, runs), kind in zip(self.unseen, self.unseen_kinds(), strict=True)
                ],
            }
        out["seconds"] = round(self.seconds, 2)
        return out

    def unseen_kinds(self) -> list[str]:
        """The layout kind of each unseen world (``arena`` for the generated arenas)."""
        arenas = len(self.unseen) - len(self.layouts)
        return ["arena"] * arenas + list(self.layouts)

    def table(self) -> str:
        """A text table: the training world, all unseen worlds, then each layout kind."""
        groups = [("world", self.world.world_id, self.runs)]
        if self.unseen:
            all_unseen = [r for _, runs in self.unseen for r in runs]
            groups.append(("unseen", f"{len(self.unseen)} worlds", all_unseen))
            kinds = self.unseen_kinds()
            for kind in dict.fromkeys(kinds):
                pairs = zip(self.unseen, kinds, strict=True)
                runs = [r for (_, rs), k in pairs if k == kind for r in rs]
                groups.append(("  " + kind, f"{kinds.count(kind)} worlds", runs))
        rows = [
            (label, ident, {**summarise([r.metrics for r in runs]), **_bounds(runs)})
            for label, ident, runs in groups
        ]
        keys = HEADLINE + STANDARD
        head = (
            f"{'':14} {'':16} {'direction':>15} {'north time':>15} {'collision avoid.':>16} "
            f"{'success':>15} {'SPL':>15} {'coll./km':>9} {'arrivals':>9} {'collisions':>10} "
            f"{'dir. bound':>10} {'dir./bound':>10}"
        )
        title = (
            f"{self.controller}: {len(self.seeds)} seeds x {self.decisions} decisions, "
            f"{self.start} starts"
        )
        if self.world.goal is not None:
            g = self.world.goal
            title += f", goal point ({g.x:g}, {g.y:g}) within {g.r:g} m"
        lines = [title, head]
        for label, ident, s in rows:
            cells = []
            for k in keys:
                m, sd = s[k]["mean"], s[k]["std"]
                if k == "collisions_per_km":
                    cells.append(f"{m:9.2f}")
                elif m is None:  # no finished episode
                    cells.append(f"{'-':>15}")
                else:
                    cells.append(f"{100 * m:6.2f} +- {100 * sd:4.1f}%")
            lines.append(
                f"{label:14} {ident:16} {cells[0]:>15} {cells[1]:>15} {cells[2]:>16} "
                f"{cells[3]:>15} {cells[4]:>15} {cells[5]:>9} {s['goal_arrivals']:>9} "
                f"{s['collisions']:>10} {percent(s['direction_bound']):>10} "
                f"{percent(s['direction_of_bound']):>10}"
            )
        return "\n".join(lines)


def _jsonable(v: Any) -> bool:
    try:
        json.dumps(v)
    except TypeError:
        return False
    return True


def percent(value: float | None, digits: int = 1) -> str:
    """A fraction as a table cell: ``12.3 %``, or ``-`` for none."""
    return "-" if value is None else f"{100 * value:.{digits}f} %"


def _bounds(runs: list[RunResult]) -> dict[str, float | None]:
    return bound_figures([(r.metrics.direction, r.direction_bound) for r in runs])


def _per_run(r: RunResult) -> dict[str, Any]:
    return {"seed": r.seed, **r.metrics.to_dict(), "seconds": round(r.seconds, 3)}


def evaluate(
    controller: str,
    world: World | None = None,
    seeds: int | list[int] = 5,
    decisions: int = PAPER_DECISIONS,
    options: dict[str, Any] | None = None,
    unseen_worlds: int = 0,
    goal_bearing_deg: float = 0.0,
    workers: int = 1,
    progress: bool = False,
    start: str = "random",
    layouts: list[str] | tuple[str, ...] = (),
    turn_worlds: bool = False,
    realism: str = "none",
    deskew: bool = False,
    movers: int = 0,
) -> Evaluation:
    """Run the protocol for each seed on ``world`` (default arena) and on unseen worlds.

    Args:
        controller: a name for :func:`selfnav.load_controller` or a model directory.
        world: the training world; ``World.generate(seed=0)`` by default.
        seeds: how many (0, 1, ...) or which.
        decisions: moves per run.
        options: controller options (``output_bias=...`` for a model, ...).
        unseen_worlds: also run every seed on this many freshly generated worlds.
        workers: processes to spread runs over (1: in this process).
        start: ``random`` (the paper's start zones) or ``initial`` (every episode
            from the initial start, facing the goal).
        layouts: also one unseen world of each of these layout kinds.
        turn_worlds: turn every generated world so its far end lies along the goal
            bearing (the given ``world`` too, when it was generated here).
        realism: a profile of :class:`selfnav.sim.realism.Realism` (``none``, ``urg04lx``,
            ``harsh``); seeded by each run's seed.
        deskew: the controller sees each scan de-skewed from odometry (a profile
            whose scans take time skews them along the robot's motion).
        movers: add this many people (moving discs) to every world, placed and headed
            by :func:`selfnav.sim.movers.scatter` with seed 0.
    """
    from selfnav.sim.realism import Realism

    Realism.profile(realism)  # fail fast on a bad name
    if decisions <= 0:
        raise ValueError(f"decisions must be > 0, got {decisions}")
    seed_list = list(range(seeds)) if isinstance(seeds, int) else [int(s) for s in seeds]
    if not seed_list:
        raise ValueError("need at least one seed")
    if unseen_worlds < 0:
        raise ValueError(f"unseen_worlds must be >= 0, got {unseen_worlds}")
    if start not in START_MODES:
        raise ValueError(f"start must be one of {', '.join(START_MODES)}, got {start!r}")
    generated = world is None
    world = world or World.generate(seed=0)
    options = dict(options or {})
    # Fail fast, in this process, on a bad name, path or option.
    if controller.strip().lower() not in NEEDS_SIM:
        load_controller(controller, **options)
    others = [World.generate(seed=UNSEEN_WORLD_SEED + k) for k in range(unseen_worlds)]
    others += [world_kinds.generate(kind, UNSEEN_WORLD_SEED) for kind in layouts]
    if turn_worlds:
        others = [turn_to_goal(w, goal_bearing_deg) for w in others]
        if generated:
            world = turn_to_goal(world, goal_bearing_deg)
    worlds = [world, *others]
    if movers:
        worlds = [scatter(w, movers, seed=0) for w in worlds]
        world = worlds[0]
    runs = [(w, s) for w in range(len(worlds)) for s in seed_list]
    started = time.perf_counter()
    if workers > 1 and len(runs) > 1:
        # Lockstep runs split into one contiguous share per worker: the same runs either way.
        shares = [
            list(share) for share in np.array_split(np.arange(len(runs)), workers) if len(share)
        ]
        dicts = [w.to_dict() for w in worlds]
        jobs = [
            (controller, options, dicts, [runs[j] for j in share], decisions, goal_bearing_deg,
             start, realism, deskew)
            for share in shares
        ]  # fmt: skip
        with process_pool(len(jobs), preload=["selfnav.evaluation.protocol"]) as pool:
            results = [r for part in pool.map(_run_job, jobs) for r in part]
    else:
        results = run_together(
            controller, options, worlds, runs, decisions, goal_bearing_deg, progress, start,
            realism, deskew,
        )  # fmt: skip
    k = len(seed_list)
    return Evaluation(
        controller=controller,
        options=options,
        decisions=decisions,
        seeds=seed_list,
        goal_bearing_deg=goal_bearing_deg,
        world=world,
        runs=results[:k],
        unseen=[(worlds[i], results[i * k : (i + 1) * k]) for i in range(1, len(worlds))],
        seconds=time.perf_counter() - started,
        start=start,
        layouts=list(layouts),
        realism=realism,
        deskew=deskew,
        movers=movers,
    )


def save_evaluation(evaluation: Evaluation, out: str | Path) -> dict[str, Path]:
    """Write ``metrics.json`` and ``trajectories.npz`` to ``out`` (the command line adds
    ``trajectories.png``, drawn by :func:`selfnav.viz.plots.plot_trajectories`)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    metrics = out / "metrics.json"
    atomic.write_json(metrics, evaluation.report())
    arrays: dict[str, np.ndarray] = {}
    for r in evaluation.runs:
        t = r.trajectory
        for name in ("starts", "ends", "decisions", "bearings_deg", "collided", "reached_goal"):
            arrays[f"seed{r.seed}_{name}"] = getattr(t, name)
        arrays[f"seed{r.seed}_path_length_m"] = t.path_length_m
    npz = out / "trajectories.npz"
    with atomic.atomic_path(npz) as tmp, tmp.open("wb") as handle:
        np.savez_compressed(handle, **arrays)  # type: ignore[arg-type]
    return {"metrics": metrics, "trajectories": npz}
