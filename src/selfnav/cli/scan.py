"""``selfnav scan``: one scan drawn in the arena beside its 1x67 and 2x67 images (Figure 2)."""

from __future__ import annotations

import argparse
from pathlib import Path

from selfnav.cli.args import finite, point
from selfnav.frames import Pose, bearing_to_yaw
from selfnav.sim.simulator import Simulator
from selfnav.sim.world import World


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "scan",
        help="draw the scan at a pose and its images (the paper's Figure 2)",
        description="Scan from a position and compass bearing in a world, and draw the scan, "
        "the raw ranges and the 1x67 and 2x67 images made from them.",
    )
    p.add_argument("--world", type=Path, required=True, metavar="W.json", help="world file")
    p.add_argument("--at", type=point, required=True, metavar="X,Y", help="robot position, m")
    p.add_argument(
        "--bearing",
        type=finite,
        required=True,
        metavar="DEG",
        help="compass bearing the robot faces, degrees clockwise from north",
    )
    p.add_argument(
        "--goal-bearing",
        type=finite,
        default=0.0,
        metavar="DEG",
        help="goal bearing for the compass row (default 0: north)",
    )
    p.add_argument("--png", type=Path, required=True, help="where to write the picture")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    world = World.load(args.world)
    sim = Simulator(world, goal_bearing_deg=args.goal_bearing)
    x, y = args.at
    pose = sim.reset(Pose(x, y, bearing_to_yaw(args.bearing)))
    from selfnav.viz.plots import save_png, scan_figure

    ranges = sim.scan()
    save_png(scan_figure(world, pose, ranges, sim.bearing_deg, args.goal_bearing), args.png)
    print(f"wrote {args.png}")
    return 0
