"""One reproduction end to end: plan the steps, run what the cache lacks, write the report.

``DIR/cache/`` holds the steps (data, models, evaluation runs), ``DIR/steps.log``
what each run did with them; everything else in ``DIR`` is rewritten from the
cache at the end of every run, so it always matches the cache.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from selfnav import atomic
from selfnav.reproduce.figures import write_figures
from selfnav.reproduce.plan import Plan, plan
from selfnav.reproduce.profiles import ReproduceProfile
from selfnav.reproduce.report import write_report
from selfnav.reproduce.results import collect_results, write_json
from selfnav.reproduce.runner import Runner, RunStats
from selfnav.reproduce.step_kinds import TASKS
from selfnav.reproduce.suite_step import publish, report_blocks, suite_task

CACHE_DIR = "cache"


@dataclass
class Outcome:
    """What a reproduction did and wrote."""

    plan: Plan
    stats: RunStats
    results: dict[str, Any]
    files: dict[str, Path]
    seconds: float


def reproduce(
    profile: ReproduceProfile,
    out: str | os.PathLike,
    workers: int = 1,
    backend: str = "local",
    progress: bool = False,
    echo: Callable[[str], None] | None = None,
    command: str = "",
) -> Outcome:
    """Run (or finish) the reproduction of ``profile`` in ``out``.

    Args:
        profile: budgets (see :mod:`selfnav.reproduce.profiles`).
        out: the output directory; reused as the cache on the next run.
        workers: processes for collection, training and evaluation.
        backend: collection backend, ``local`` or ``ray``.
        progress: progress bars during collection.
        echo: called with a line per step (ran or reused).
        command: the command line, for the report.
    """
    if backend not in ("local", "ray"):
        raise ValueError(f"unknown backend {backend!r}: expected local or ray")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers <= 0:
        raise ValueError(f"workers must be a whole number > 0, got {workers!r}")
    started = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    the_plan = plan(profile)
    runner = Runner(
        out / CACHE_DIR,
        {**TASKS, "suite": suite_task},
        workers=workers,
        context={"workers": workers, "backend": backend, "progress": progress},
        log=out / "steps.log",
        echo=echo,
    )
    stats = runner.run(the_plan.steps())
    results = collect_results(the_plan, runner.cache)
    files: dict[str, Path] = {"results": write_json(results, out / "results.json")}
    files.update(write_figures(the_plan, runner.cache, results, out))
    # The generalisation table: its own files (results.json holds the paper's only).
    files.update(publish(runner.cache, the_plan.extra[0], out))
    seconds = time.perf_counter() - started
    run_info = {
        "ran": len(stats.ran),
        "reused": len(stats.reused),
        "seconds": seconds,
        "by_kind": stats.seconds_by_kind(),
        "command": command or f"selfnav reproduce --profile {profile.name} --out {out}",
    }
    files.update(write_report(results, run_info, out, report_blocks(out)))
    timings = {
        "seconds": round(time.perf_counter() - started, 2),
        "steps_seconds": round(stats.seconds, 2),
        "ran": run_info["ran"],
        "reused": run_info["reused"],
        "step_seconds_by_kind": run_info["by_kind"],
        "workers": workers,
        "backend": backend,
    }
    files["timings"] = out / "timings.json"
    atomic.write_json(files["timings"], timings)
    return Outcome(the_plan, stats, results, files, time.perf_counter() - started)
