"""``selfnav drive`` and ``selfnav watch``: the window (pygame-ce, an optional extra)."""

from __future__ import annotations

import argparse
from pathlib import Path

from selfnav.cli.args import finite, positive_int, run_file


def _world(args: argparse.Namespace):
    from selfnav.sim.world import World

    return World.load(args.world) if args.world else World.generate(seed=args.world_seed)


def register(sub: argparse._SubParsersAction) -> None:
    drive = sub.add_parser(
        "drive",
        help="drive the robot by hand in a window; every move becomes a 'human' record",
        description="Arrow keys drive (up: straight, left, right); Esc or q stops. Recorded "
        "under the paper's supervised protocol: reset on a collision, at the goal end, and "
        "after five decisions in sector N. Records are flushed every --chunk decisions.",
    )
    drive.add_argument(
        "--out",
        type=Path,
        required=True,
        metavar="DATA",
        help="records directory (existing shards are kept)",
    )
    drive.add_argument("--world", type=Path, metavar="W.json", help="world (default arena)")
    drive.add_argument("--world-seed", type=int, default=0, help="default arena's seed (0)")
    drive.add_argument("--seed", type=int, default=0, help="seed of the resets (0)")
    drive.add_argument("--goal-bearing", type=finite, default=0.0, metavar="DEG")
    drive.add_argument("--chunk", type=positive_int, default=200, help="decisions per shard")
    drive.set_defaults(func=run_drive)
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
    watch.set_defaults(func=run_watch)


def run_drive(args: argparse.Namespace) -> int:
    from selfnav.collection.manual import ManualSession
    from selfnav.sim.simulator import Simulator
    from selfnav.viz.window import View, drive_by_hand

    world = _world(args)
    sim = Simulator(world, seed=args.seed, goal_bearing_deg=args.goal_bearing)
    session = ManualSession(sim, args.out, seed=args.seed, chunk=args.chunk)
    view = View(world)
    try:
        drive_by_hand(session, view)
    finally:
        view.close()
    print(
        f"{session.decisions} decisions, {session.collisions} collisions; "
        f"{len(session.shards)} shard(s) in {args.out}"
    )
    return 0


def run_watch(args: argparse.Namespace) -> int:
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

    world = _world(args)
    sim = Simulator(world, seed=args.seed)
    options = {"sim": sim} if args.controller == "expert" else {}
    controller = load_controller(args.controller, **options)
    view = View(world)
    try:
        watch_live(sim, controller, args.decisions, view, fps=args.fps)
    finally:
        view.close()
    return 0
