"""Success and direction on unseen worlds of every kind: issue 10's must-hold check.

Each controller (a model directory, or ``vfh``, ``potential-field``, ``expert``...)
runs the protocol on ``--worlds`` unseen worlds of each kind (``layouts.generate(kind,
1000 + k)``, k = 0..worlds - 1, seeds no training uses), ``--seeds`` runs of
``--decisions`` each. Per kind it prints success pooled over the runs (arrivals /
(arrivals + collisions)) and the mean and sample std over runs of success and
direction, then a markdown table. With ``--goal-bearing 90`` every world is turned so
its far end lies east (the same course, the goal in the east).

    .venv/bin/python benchmarks/bench_unseen.py MODEL vfh --kinds corridors office maze
    .venv/bin/python benchmarks/bench_unseen.py MODEL --kinds all --goal-bearing 90
"""

from __future__ import annotations

import argparse
import json
import time

from selfnav.evaluation.metrics import summarise
from selfnav.evaluation.protocol import UNSEEN_WORLD_SEED, RunResult, evaluate
from selfnav.sim import layouts
from selfnav.sim.arena_variants import turn_to_goal


def runs_on(controller: str, kind: str, args: argparse.Namespace) -> list[RunResult]:
    """Every run of ``controller`` on the unseen worlds of ``kind``."""
    runs = []
    for k in range(args.worlds):
        world = layouts.generate(kind, UNSEEN_WORLD_SEED + k)
        if args.goal_bearing % 360:
            world = turn_to_goal(world, args.goal_bearing)
        evaluation = evaluate(
            controller,
            world=world,
            seeds=args.seeds,
            decisions=args.decisions,
            goal_bearing_deg=args.goal_bearing,
            workers=args.workers,
            start=args.start,
        )
        runs += evaluation.runs
    return runs


def summary(controller: str, kind: str, runs: list[RunResult]) -> dict[str, object]:
    """The figures printed for one controller and kind, in percent."""
    figures = summarise([r.metrics for r in runs])
    success, direction = figures["success_rate"], figures["direction"]
    return {
        "controller": controller,
        "kind": kind,
        "runs": figures["runs"],
        "arrivals": figures["goal_arrivals"],
        "collisions": figures["collisions"],
        "success_pooled_percent": _percent(figures["success_pooled"]),
        "success_mean_percent": _percent(success["mean"]),
        "success_std_percent": _percent(success["std"]),
        "direction_mean_percent": _percent(direction["mean"]),
        "direction_std_percent": _percent(direction["std"]),
    }


def _percent(share: float | None) -> float | None:
    return None if share is None else round(100 * share, 1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("controllers", nargs="+", help="model directories or built-in names")
    parser.add_argument("--kinds", nargs="+", default=["all"], help="layout kinds (all: every)")
    parser.add_argument("--worlds", type=int, default=10)
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--decisions", type=int, default=3000)
    parser.add_argument("--goal-bearing", type=float, default=0.0)
    parser.add_argument("--start", choices=("random", "initial"), default="random")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    kinds = layouts.KINDS if args.kinds == ["all"] else layouts.check_kinds(args.kinds, "--kinds")
    rows = []
    for controller in args.controllers:
        for kind in kinds:
            start = time.perf_counter()
            row = summary(controller, kind, runs_on(controller, kind, args))
            row["seconds"] = round(time.perf_counter() - start, 1)
            print(json.dumps(row), flush=True)
            rows.append(row)
    print("\n| controller | kind | success (pooled) | success (mean ± std) | direction | a / c |")
    print("|---|---|---:|---:|---:|---:|")
    for r in rows:
        print(
            f"| {r['controller']} | {r['kind']} | {r['success_pooled_percent']} % | "
            f"{r['success_mean_percent']} ± {r['success_std_percent']} % | "
            f"{r['direction_mean_percent']} ± {r['direction_std_percent']} % | "
            f"{r['arrivals']} / {r['collisions']} |"
        )


if __name__ == "__main__":
    main()
