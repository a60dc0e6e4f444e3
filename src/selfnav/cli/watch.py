"""``selfnav watch``: watch a controller drive live, or replay a saved run, in a window
(pygame-ce, an optional extra)."""

from __future__ import annotations

import argparse
from pathlib import Path

from selfnav.cli.args import positive_int, run_file, world_from_args


def register(sub: argparse._SubParsersAction) -> None:
    watch = sub.add_parser(
        "watch",
        help="watch a controller drive live, or replay a saved run, in a window",
        description="With RUN (a directory with run.npz and world.json, or the .npz), replay "
        "it; otherwise drive --controller live in the world.",
    )
    watch.add_argument("run", type=Path, nargs="?", metavar="RUN", help="run to replay")
    watch.add_argument(
        "--controller",
        default="greedy",
        help="controller to watch live: a name, a model directory or an .onnx file",
    )
    watch.add_argument("--decisions", type=positive_int, default=500)
    watch.add_argument("--world", type=Path, metavar="W.json", help="world (default arena)")
    watch.add_argument("--world-seed", type=int, default=0, help="default arena's seed (0)")
    watch.add_argument("--seed", type=int, default=0, help="run seed (0)")
    watch.add_argument("--fps", type=positive_int, default=8)
    watch.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from selfnav.sim.world import World
    from selfnav.viz.window import View, replay, watch_live

    if args.run is not None:
        from selfnav.evaluation.rollout import Trajectory

        source = run_file(args.run)
        world = World.load(args.world or source.parent / "world.json")
        run = Trajectory.load(source)
        view = View(world)
        try:
            replay(run, view, fps=args.fps)
        finally:
            view.close()
        return 0
    from selfnav.controllers.registry import load_controller
    from selfnav.sim.simulator import Simulator

    world = world_from_args(args)
    sim = Simulator(world, seed=args.seed)
    options = {"sim": sim} if args.controller == "expert" else {}
    controller = load_controller(args.controller, **options)
    view = View(world)
    try:
        watch_live(sim, controller, args.decisions, view, fps=args.fps)
    finally:
        view.close()
    return 0
