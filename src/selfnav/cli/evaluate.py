"""``selfnav evaluate``: the paper's protocol for one controller (SPEC section 9), or
(``--suite``) the generalisation table of many (:mod:`selfnav.evaluation.suite`).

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
    names,
    non_negative_int,
    output_path,
    positive_int,
    world_from_args,
)
from selfnav.cli.world import with_goal, zone
from selfnav.evaluation.protocol import PAPER_DECISIONS
from selfnav.evaluation.suite import MOTIONS, WORLDS
from selfnav.sim.realism import PROFILES

#: Moves per run in a --suite cell unless --decisions says otherwise.
SUITE_DECISIONS = 200


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "evaluate",
        help="run the paper's evaluation protocol for a controller",
        description="Start at the initial zone, make --decisions moves with resets on collision "
        "or at the goal end, for each seed; CONTROLLER is a model directory, an exported "
        ".onnx file, or one of expert, greedy, potential-field, random, vfh.",
    )
    p.add_argument(
        "controller",
        metavar="CONTROLLER",
        nargs="*",
        help="model directory, .onnx file, or controller name (with --suite: any number, "
        "added to expert, vfh, potential-field and greedy)",
    )
    p.add_argument("--out", type=output_path, required=True, metavar="DIR", help="output directory")
    p.add_argument("--output-bias", type=finite, metavar="X", help="CNN output bias x (0..0.25)")
    p.add_argument(
        "--decisions",
        type=positive_int,
        help=f"moves per run ({PAPER_DECISIONS}; --suite: {SUITE_DECISIONS})",
    )
    p.add_argument("--seeds", type=positive_int, help="runs, seeds 0..N-1 (5; --suite: 1)")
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
        "--goal",
        type=zone,
        metavar="X,Y[,R]",
        help="a goal point (m, world frame) and tolerance R (0.5): steer for its bearing, "
        "stop within R, success and SPL at the point; replaces the world's own goal "
        "(unseen worlds keep theirs)",
    )
    p.add_argument(
        "--start",
        choices=("random", "initial"),
        help="where episodes start after a reset: the paper's random start zones (default) "
        "or the initial start zone, facing the goal (--suite's default)",
    )
    p.add_argument("--shield", action="store_true", help="run a model behind the safety shield")
    p.add_argument(
        "--realism",
        choices=PROFILES,
        default="none",
        help="sensor and motion realism profile (default: none, the perfect robot)",
    )
    p.add_argument(
        "--deskew",
        action="store_true",
        help="the controller sees each scan de-skewed from odometry (with a realism profile "
        "whose scans take time)",
    )
    p.add_argument(
        "--movers",
        type=non_negative_int,
        default=0,
        metavar="N",
        help="add N people walking at 0.8 m/s, bouncing off walls, to every world (seeded; 0)",
    )
    p.add_argument(
        "--workers", type=positive_int, help="worker processes (default: min(runs, CPUs))"
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    g = p.add_argument_group("generalisation table (--suite)")
    g.add_argument(
        "--suite",
        action="store_true",
        help="every controller x world kind x realism x static/moving: suite.json, suite.csv, "
        "suite.md, suite.png",
    )
    g.add_argument(
        "--suite-worlds", type=names, default=WORLDS, metavar="K1,K2", help="world kinds (all)"
    )
    g.add_argument(
        "--suite-realism", type=names, default=PROFILES, metavar="R1,R2", help="profiles (all)"
    )
    g.add_argument(
        "--suite-motion", type=names, default=MOTIONS, metavar="static,moving", help="(both)"
    )
    g.add_argument(
        "--suite-movers",
        type=positive_int,
        default=4,
        metavar="N",
        help="people in the moving worlds (4)",
    )
    g.add_argument(
        "--no-builtins",
        action="store_true",
        help="only the CONTROLLERs given, not expert, vfh, potential-field and greedy",
    )
    p.set_defaults(func=run)


def run_suite_command(args: argparse.Namespace) -> int:
    """``--suite``: the generalisation table into ``--out``."""
    from selfnav.evaluation.suite import CONTROLLERS, run_suite, save_suite
    from selfnav.viz.suite import plot_suite

    for flag in ("world", "goal", "output_bias"):
        if getattr(args, flag) is not None:
            raise ValueError(f"--{flag.replace('_', '-')} does not apply to --suite")
    if args.layouts or args.unseen_worlds or args.movers or args.realism != "none":
        raise ValueError(
            "--layouts, --unseen-worlds, --movers and --realism do not apply to "
            "--suite (use --suite-worlds, --suite-movers, --suite-realism)"
        )
    controllers = [*(() if args.no_builtins else CONTROLLERS), *args.controller]
    if not controllers:
        raise ValueError("--no-builtins needs at least one CONTROLLER")
    workers = capped_workers("evaluate", args.workers) if args.workers else 1
    suite = run_suite(
        controllers,
        args.suite_worlds,
        args.suite_realism,
        args.suite_motion,
        movers=args.suite_movers,
        seeds=args.seeds or 1,
        decisions=args.decisions or SUITE_DECISIONS,
        start=args.start or "initial",
        workers=workers,
        progress=not args.quiet,
    )
    files = save_suite(suite, args.out)
    files["png"] = plot_suite(suite.rows(), Path(args.out) / "suite.png")
    print(suite.markdown(), end="")
    print(f"wrote {', '.join(str(f) for f in files.values())} in {suite.seconds:.1f} s")
    return 0


def run(args: argparse.Namespace) -> int:
    from selfnav.evaluation.protocol import evaluate, save_evaluation
    from selfnav.sim.arena_variants import turn_to_goal
    from selfnav.sim.layouts import parse_kinds
    from selfnav.viz.plots import plot_trajectories

    check_output_dir(args.out)
    if args.suite:
        return run_suite_command(args)
    if len(args.controller) != 1:
        raise ValueError(
            f"give one CONTROLLER (got {len(args.controller)}); several go with --suite"
        )
    args.controller = args.controller[0]
    args.decisions = args.decisions or PAPER_DECISIONS
    args.seeds = args.seeds or 5
    args.start = args.start or "random"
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
    if args.goal:
        world = with_goal(world, args.goal)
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
        deskew=args.deskew,
        movers=args.movers,
    )
    files = save_evaluation(evaluation, args.out)
    files["plot"] = plot_trajectories(evaluation, Path(args.out) / "trajectories.png")
    print(evaluation.table())
    print(f"wrote {files['metrics']}, {files['plot']}, {files['trajectories']}")
    return 0
