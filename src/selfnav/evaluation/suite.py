"""The generalisation table: every controller on every kind of world, perfect and
realistic robots, static and moving obstacles.

One *cell* is a controller on one world under one realism profile, static or with
people walking through (:func:`selfnav.sim.movers.scatter`); its figures pool the
runs of every seed (the paper's protocol, :func:`selfnav.evaluation.protocol.run_one`).
Worlds are the layout kinds of :mod:`selfnav.sim.layouts`, generated with
``UNSEEN_WORLD_SEED`` so no controller trained on them, and ``map``: the office
floor shipped as :data:`selfnav.sim.maps.SAMPLE_MAP`, judged at its goal point.
Cells are independent, so they spread over worker processes and give the same
figures with any number of them.
"""

from __future__ import annotations

import csv
import io
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tqdm.auto import tqdm

from selfnav import atomic
from selfnav.controllers.registry import NEEDS_SIM, load_controller
from selfnav.evaluation.metrics import bound_figures, summarise
from selfnav.evaluation.protocol import UNSEEN_WORLD_SEED, RunResult, percent, run_one
from selfnav.evaluation.rollout import START_MODES
from selfnav.pools import process_pool
from selfnav.sim import layouts
from selfnav.sim.maps import SAMPLE_MAP
from selfnav.sim.movers import scatter
from selfnav.sim.realism import PROFILES
from selfnav.sim.world import World

SUITE_FORMAT = "selfnav-suite/1"
#: The built-in controllers of every table; models are added by path.
CONTROLLERS = ("expert", "vfh", "potential-field", "greedy")
#: Every world kind: the generator's layouts and the shipped map.
WORLDS = (*layouts.KINDS, "map")
MOTIONS = ("static", "moving")
#: The figures of each cell, in table order.
FIGURES = ("direction", "success_rate", "spl", "collision_avoidance", "collisions_per_km")


def suite_world(kind: str, moving: bool, movers: int, base: World | None = None) -> World:
    """The world of a column: a layout kind (or ``map``; ``base`` if already built), with
    ``movers`` people if moving."""
    if kind not in WORLDS:
        raise ValueError(f"unknown world kind {kind!r}: expected one of {', '.join(WORLDS)}")
    if base is None:
        base = (
            World.from_map(SAMPLE_MAP)
            if kind == "map"
            else layouts.generate(kind, UNSEEN_WORLD_SEED)
        )
    return scatter(base, movers, seed=0) if moving else base


@dataclass(frozen=True)
class Cell:
    """One controller in one world, realism and motion: its runs, pooled."""

    controller: str
    world: str
    realism: str
    motion: str
    world_id: str
    runs: list[RunResult] = field(default_factory=list)
    label: str = ""

    def row(self) -> dict[str, Any]:
        """The cell as one flat record: its labels, then mean figures (None: no episode)."""
        s = summarise([r.metrics for r in self.runs])
        return {
            "controller": self.label or Path(self.controller).name,
            "world": self.world,
            "realism": self.realism,
            "motion": self.motion,
            "world_id": self.world_id,
            **{k: s[k]["mean"] for k in FIGURES},
            **bound_figures([(r.metrics.direction, r.direction_bound) for r in self.runs]),
            "episodes": s["episodes"],
            "goal_arrivals": s["goal_arrivals"],
            "collisions": s["collisions"],
            "runs": s["runs"],
        }


@dataclass
class Suite:
    """A whole table; :meth:`report` is what ``suite.json`` holds."""

    cells: list[Cell]
    decisions: int
    seeds: list[int]
    movers: int
    start: str
    seconds: float = 0.0

    def rows(self) -> list[dict[str, Any]]:
        return [c.row() for c in self.cells]

    def report(self, timed: bool = True) -> dict[str, Any]:
        """The table as JSON; ``timed=False`` leaves out the wall time, so that the same
        seeds give the same bytes (a reproduction's cached step)."""
        out: dict[str, Any] = {
            "format": SUITE_FORMAT,
            "decisions": self.decisions,
            "seeds": self.seeds,
            "movers": self.movers,
            "start": self.start,
            "rows": self.rows(),
        }
        if timed:
            out["seconds"] = round(self.seconds, 2)
        return out

    def markdown(self) -> str:
        """The table as Markdown: one line per cell, percentages."""
        head = (
            "| controller | world | realism | motion | direction | success | SPL | coll. avoid. "
            "| direction bound | direction / bound |"
        )
        lines = [head, "|" + "---|" * 10]
        for r in self.rows():
            cells = [percent(r[k]) for k in ("direction", "success_rate", "spl")]
            cells.append(percent(r["collision_avoidance"], 2))
            cells += [percent(r["direction_bound"]), percent(r["direction_of_bound"])]
            lines.append(
                f"| {r['controller']} | {r['world']} | {r['realism']} | {r['motion']} | "
                + " | ".join(cells)
                + " |"
            )
        return "\n".join(lines) + "\n"

    def csv(self) -> str:
        rows = self.rows()
        buffer = io.StringIO()
        writer = csv.DictWriter(buffer, fieldnames=list(rows[0]), lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
        return buffer.getvalue()


def _job(args: tuple) -> list[RunResult]:
    controller, world, seeds, decisions, start, realism = args
    if not isinstance(world, World):  # sent to a worker as its dictionary
        world = World.from_dict(world)
    return [
        run_one(controller, {}, world, s, decisions, start=start, realism=realism) for s in seeds
    ]


def run_suite(
    controllers: list[str] | tuple[str, ...] = CONTROLLERS,
    worlds: list[str] | tuple[str, ...] = WORLDS,
    realisms: list[str] | tuple[str, ...] = PROFILES,
    motions: list[str] | tuple[str, ...] = MOTIONS,
    movers: int = 4,
    seeds: int = 1,
    decisions: int = 200,
    start: str = "initial",
    workers: int = 1,
    progress: bool = False,
    labels: dict[str, str] | None = None,
) -> Suite:
    """Every controller x world x realism x motion, ``seeds`` runs of ``decisions`` each.

    Args:
        controllers: names for :func:`selfnav.load_controller` or model paths (the
            paper's CNNs, self-trained ones).
        worlds: kinds from :data:`WORLDS`.
        realisms: profiles of :class:`selfnav.sim.realism.Realism`.
        motions: ``static`` and/or ``moving`` (``movers`` people walking through).
        start: ``initial`` (every episode a full traverse from start zone 0) or
            ``random`` (the paper's start zones).
        workers: processes the cells spread over.
        progress: a progress bar over the cells.
        labels: names to show for controllers (default: a path's last part).
    """
    for name, given, allowed in (
        ("realism", realisms, PROFILES),
        ("motion", motions, MOTIONS),
        ("world", worlds, WORLDS),
    ):
        for value in given:
            if value not in allowed:
                raise ValueError(f"unknown {name} {value!r}: expected one of {', '.join(allowed)}")
    if decisions <= 0 or seeds <= 0:
        raise ValueError(f"decisions and seeds must be > 0, got {decisions} and {seeds}")
    if start not in START_MODES:
        raise ValueError(f"start must be one of {', '.join(START_MODES)}, got {start!r}")
    if "moving" in motions and movers <= 0:
        raise ValueError(f"a moving column needs movers > 0, got {movers}")
    if not (controllers and worlds and realisms and motions):
        raise ValueError("the suite needs at least one controller, world, realism and motion")
    for c in controllers:  # fail fast, here, on a bad name or model path
        if c.strip().lower() not in NEEDS_SIM:
            load_controller(c)
    bases = {k: suite_world(k, False, 0) for k in worlds}
    built = {
        (k, m): suite_world(k, m == "moving", movers, bases[k]) for k in worlds for m in motions
    }
    ids = {key: w.world_id for key, w in built.items()}
    grid = [(c, k, r, m) for c in controllers for k in worlds for r in realisms for m in motions]
    seed_list = list(range(seeds))
    pooled = workers > 1 and len(grid) > 1
    jobs = [
        (c, built[k, m].to_dict() if pooled else built[k, m], seed_list, decisions, start, r)
        for c, k, r, m in grid
    ]
    started = time.perf_counter()
    bar = tqdm(total=len(jobs), desc="suite", unit="cell", disable=not progress)
    if pooled:
        with process_pool(min(workers, len(jobs)), preload=["selfnav.evaluation.suite"]) as pool:
            results = []
            for runs in pool.map(_job, jobs):
                results.append(runs)
                bar.update()
    else:
        results = []
        for job in jobs:
            results.append(_job(job))
            bar.update()
    bar.close()
    cells = [
        Cell(c, k, r, m, ids[k, m], runs, (labels or {}).get(c, ""))
        for (c, k, r, m), runs in zip(grid, results, strict=True)
    ]
    return Suite(cells, decisions, seed_list, movers, start, time.perf_counter() - started)


def save_suite(suite: Suite, out: str | Path, timed: bool = True) -> dict[str, Path]:
    """``suite.json`` (with its wall time unless ``timed=False``), ``suite.csv`` and
    ``suite.md`` in ``out`` (the command line and the report add ``suite.png``,
    :func:`selfnav.viz.suite.plot_suite`)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    files = {"json": out / "suite.json", "csv": out / "suite.csv", "markdown": out / "suite.md"}
    atomic.write_json(files["json"], suite.report(timed))
    atomic.write_text(files["csv"], suite.csv())
    atomic.write_text(files["markdown"], suite.markdown())
    return files
