"""``selfnav drive``: drive the robot by hand in a window (pygame-ce, an optional extra);
every move becomes a ``human`` record."""

from __future__ import annotations

import argparse
from pathlib import Path

from selfnav.cli.args import finite, positive_int, world_from_args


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
    drive.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from selfnav.collection.manual import ManualSession
    from selfnav.sim.simulator import Simulator
    from selfnav.viz.window import View, drive_by_hand

    world = world_from_args(args)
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
