"""``selfnav evaluate``: the paper's protocol for one controller (SPEC section 9).

Writes ``metrics.json`` (direction, north time and collision avoidance as
``{"mean", "std"}`` fractions, per-seed figures, goal arrivals, resets; unseen
worlds if asked), ``trajectories.png`` (the paper's Figure 6) and
``trajectories.npz``, and prints a table.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from selfnav.cli.args import (
    capped_workers,
    check_output_dir,
    finite,
    non_negative_int,
    output_path,
    positive_int,
    world_from_args,
)
from selfnav.evaluation.protocol import PAPER_DECISIONS
from selfnav.sim.realism import PROFILES


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "evaluate",
        help="run the paper's evaluation protocol for a controller",
        description="Start at the initial zone, make --decisions moves with resets on collision "
        "or at the goal end, for each seed; CONTROLLER is a model directory, an exported "
        ".onnx file, or one of expert, greedy, potential-field, random, vfh.",
    )
    p.add_argument(
        "controller", metavar="CONTROLLER", help="model directory, .onnx file, or controller name"
    )
    p.add_argument("--out", type=output_path, required=True, metavar="DIR", help="output directory")
    p.add_argument("--output-bias", type=finite, metavar="X", help="CNN output bias x (0..0.25)")
    p.add_argument(
        "--decisions",
        type=positive_int,
        default=PAPER_DECISIONS,
        help=f"moves per run ({PAPER_DECISIONS})",
    )
    p.add_argument("--seeds", type=positive_int, default=5, help="runs, seeds 0..N-1 (5)")
    p.add_argument("--world", type=Path, metavar="W.json", help="world (default arena seed 0)")
    p.add_argument("--world-seed", type=int, default=0, help="default arena's seed (0)")
    p.add_argument(
        "--unseen-worlds",
        type=non_negative_int,
        default=0,
        metavar="K",
        help="also on K new worlds",
    )
    p.add_argument(
        "--layouts",
        default="",
        metavar="K1,K2",
        help="also one unseen world of each layout kind (all: every kind but arena)",
    )
    p.add_argument(
        "--goal-bearing",
        type=finite,
        default=0.0,
        help="goal bearing, degrees (0); generated worlds are turned by quarter turns so "
        "their far end lies along it (90: the same courses with the goal in the east)",
    )
    p.add_argument(
        "--start",
        choices=("random", "initial"),
        default="random",
        help="where episodes start after a reset: the paper's random start zones (default) "
        "or the initial start zone, facing the goal",
    )
    p.add_argument("--shield", action="store_true", help="run a model behind the safety shield")
    p.add_argument(
        "--realism",
        choices=PROFILES,
        default="none",
        help="sensor and motion realism profile (default: none, the perfect robot)",
    )
    p.add_argument(
        "--workers", type=positive_int, help="worker processes (default: min(runs, CPUs))"
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from selfnav.evaluation.protocol import evaluate, save_evaluation
    from selfnav.sim.arena_variants import turn_to_goal
    from selfnav.sim.layouts import parse_kinds
    from selfnav.viz.plots import plot_trajectories

    check_output_dir(args.out)
    options = {}
    if args.output_bias is not None:
        if args.output_bias < 0:
            raise ValueError(f"--output-bias must be >= 0, got {args.output_bias:g}")
        options["output_bias"] = args.output_bias
    if args.shield:
        options["shield"] = True
    layouts = list(parse_kinds(args.layouts, "--layouts"))
    world = world_from_args(args)
    # A generated world is turned so that its far end lies along a quarter-turn goal
    # bearing: --goal-bearing 90 is then the same course with the goal in the east.
    turn = args.world is None and float(args.goal_bearing) % 90.0 == 0.0
    if turn:
        world = turn_to_goal(world, args.goal_bearing)
    runs = args.seeds * (1 + args.unseen_worlds + len(layouts))
    workers = (
        capped_workers("evaluate", args.workers)
        if args.workers
        else max(1, min(runs, os.cpu_count() or 1))
    )
    evaluation = evaluate(
        args.controller,
        world,
        seeds=args.seeds,
        decisions=args.decisions,
        options=options,
        unseen_worlds=args.unseen_worlds,
        goal_bearing_deg=args.goal_bearing,
        workers=workers,
        progress=not args.quiet and workers == 1,
        start=args.start,
        layouts=layouts,
        turn_worlds=turn,
        realism=args.realism,
    )
    files = save_evaluation(evaluation, args.out)
    files["plot"] = plot_trajectories(evaluation, Path(args.out) / "trajectories.png")
    print(evaluation.table())
    print(f"wrote {files['metrics']}, {files['plot']}, {files['trajectories']}")
    return 0
