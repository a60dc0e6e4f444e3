"""One reproduction end to end: plan the steps, run what the cache lacks, write the report.

``DIR/cache/`` holds the steps (data, models, evaluation runs), ``DIR/steps.log``
what each run did with them; everything else in ``DIR`` is rewritten from the
cache at the end of every run, so it always matches the cache.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from selfnav import atomic
from selfnav.executors import BACKENDS, import_ray, ray_connection
from selfnav.reproduce.beyond import beyond_results, write_beyond
from selfnav.reproduce.beyond import blocks as beyond_blocks
from selfnav.reproduce.beyond_plan import BUDGETS, BeyondBudget, beyond_plan
from selfnav.reproduce.beyond_steps import TASKS as BEYOND_TASKS
from selfnav.reproduce.plan import Plan, plan
from selfnav.reproduce.profiles import ReproduceProfile
from selfnav.reproduce.report import write_report
from selfnav.reproduce.results import collect_results, write_json
from selfnav.reproduce.runner import Runner, RunStats, Task, start_workers
from selfnav.reproduce.step_kinds import BATCHES, TASKS
from selfnav.reproduce.suite_step import publish, report_blocks, suite_task

if TYPE_CHECKING:
    from selfnav.reproduce.figures import EarlyFigures

#: Names of the self-trained network's generalisation table files (``beyond-suite.json``...).
BEYOND_SUITE_PREFIX = "beyond-"

CACHE_DIR = "cache"


@dataclass
class Outcome:
    """What a reproduction did and wrote."""

    plan: Plan
    stats: RunStats
    results: dict[str, Any]
    files: dict[str, Path]
    seconds: float
    beyond: RunStats | None = None


def reproduce(
    profile: ReproduceProfile,
    out: str | os.PathLike,
    workers: int = 1,
    backend: str = "local",
    address: str | None = None,
    progress: bool = False,
    echo: Callable[[str], None] | None = None,
    command: str = "",
    beyond: BeyondBudget | bool = True,
    tasks: Mapping[str, Task] | None = None,
) -> Outcome:
    """Run (or finish) the reproduction of ``profile`` in ``out``.

    Args:
        profile: budgets (see :mod:`selfnav.reproduce.profiles`).
        out: the output directory; reused as the cache on the next run.
        workers: processes (or concurrent Ray tasks) for collection, training and evaluation.
        backend: where the steps run: ``local`` processes, or ``ray`` (every step's work
            as Ray tasks; the same results.json).
        address: the Ray cluster (``None``: ``RAY_ADDRESS``, else a Ray on this machine).
        progress: progress bars during collection.
        echo: called with a line per step (ran or reused).
        command: the command line, for the report.
        beyond: the "Beyond the paper" section's budget; ``True``: the profile's
            (:data:`~selfnav.reproduce.beyond_plan.BUDGETS`, none for ``smoke``), ``False``: none.
        tasks: more step kinds (the command line adds ``rl``, the RL baselines).
    """
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}: expected one of {', '.join(BACKENDS)}")
    if address is not None and backend != "ray":
        raise ValueError(f"a Ray address ({address}) needs backend ray, got {backend!r}")
    if backend == "ray":
        import_ray()  # before anything is written
    if isinstance(workers, bool) or not isinstance(workers, int) or workers <= 0:
        raise ValueError(f"workers must be a whole number > 0, got {workers!r}")
    started = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    # The workers' fork server imports torch while this process plans and imports the
    # figures (and matplotlib: why they are imported here, not with this module).
    start_workers(backend, workers)
    the_plan = plan(profile)
    from selfnav.reproduce.figures import EarlyFigures, write_figures

    runner = Runner(
        out / CACHE_DIR,
        {**TASKS, "suite": suite_task},
        workers=workers,
        context={"workers": workers, "backend": backend, "address": address, "progress": progress},
        log=out / "steps.log",
        echo=echo,
        batches=BATCHES,
        backend=backend,
        address=address,
    )
    # One Ray connection serves every step (collection's chunks too), both sections.
    with ray_connection(address) if backend == "ray" else contextlib.nullcontext():
        stats, drawn = _run_paper(the_plan, runner, EarlyFigures(the_plan, runner.cache, out))
        results = collect_results(the_plan, runner.cache)
        files: dict[str, Path] = {"results": write_json(results, out / "results.json")}
        files.update(write_figures(the_plan, runner.cache, results, out, drawn))
        seconds = time.perf_counter() - started
        # The generalisation table, timed apart: its own files (results.json holds the
        # paper's only).
        suite = runner.run(the_plan.extra, settled=[*stats.ran, *stats.reused])
        files.update(publish(runner.cache, the_plan.extra[0], out))
        stats.add(suite)
        budget = BUDGETS.get(profile.name) if beyond is True else beyond or None
        section: tuple[RunStats, list[tuple]] | None = None
        if budget is not None:
            runner.tasks = {**TASKS, "suite": suite_task, **BEYOND_TASKS, **(tasks or {})}
            section = _beyond(profile, the_plan, budget, runner, out, files)
    run_info = {
        "ran": len(stats.ran),
        "reused": len(stats.reused),
        "seconds": seconds,
        "by_kind": stats.seconds_by_kind(),
        "command": command or f"selfnav reproduce --profile {profile.name} --out {out}",
    }
    if section is not None:
        run_info["beyond"] = {
            "ran": len(section[0].ran),
            "reused": len(section[0].reused),
            "seconds": section[0].seconds,
        }
    extra = [*report_blocks(out), *(section[1] if section else ())]
    files.update(write_report(results, run_info, out, extra))
    timings = {
        "seconds": round(time.perf_counter() - started, 2),
        "steps_seconds": round(stats.seconds, 2),
        "ran": run_info["ran"],
        "reused": run_info["reused"],
        "step_seconds_by_kind": run_info["by_kind"],
        "workers": workers,
        "backend": backend,
    }
    timings["paper_seconds"] = round(seconds, 2)
    timings["suite_seconds"] = round(suite.seconds, 2)
    if section is not None:
        timings["beyond_seconds"] = round(section[0].seconds, 2)
        timings["beyond_step_seconds_by_kind"] = section[0].seconds_by_kind()
    files["timings"] = out / "timings.json"
    atomic.write_json(files["timings"], timings)
    return Outcome(
        the_plan,
        stats,
        results,
        files,
        time.perf_counter() - started,
        None if section is None else section[0],
    )


def _run_paper(
    the_plan: Plan, runner: Runner, figures: EarlyFigures
) -> tuple[RunStats, dict[str, Path]]:
    """The paper's steps, with the figures that need no results drawn beside them."""
    runner.on_step = figures.step_done
    try:
        stats = runner.run([s for s in the_plan.steps() if s not in the_plan.extra])
    finally:
        runner.on_step = None
        drawn = figures.finish()
    return stats, drawn


def _beyond(
    profile: ReproduceProfile,
    the_plan: Plan,
    budget: BeyondBudget,
    runner: Runner,
    out: Path,
    files: dict[str, Path],
) -> tuple[RunStats, list[tuple]]:
    """Run the "Beyond the paper" steps (timed on their own) and write their files."""
    bplan = beyond_plan(profile, the_plan, budget, with_rl="rl" in runner.tasks)
    stats = runner.run(bplan.steps())
    results = beyond_results(bplan, runner.cache, profile)
    files.update(write_beyond(results, bplan, runner.cache, out))
    files.update(publish(runner.cache, bplan.suite, out, prefix=BEYOND_SUITE_PREFIX))
    trained = {"selftrain": bplan.selftrain, **bplan.rl}
    costs = {name: float(runner.cache.info(s)["seconds"]) for name, s in trained.items()}
    suite = report_blocks(out, prefix=BEYOND_SUITE_PREFIX)
    return stats, [*beyond_blocks(results, costs), *suite]
