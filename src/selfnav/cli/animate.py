"""``selfnav animate``: an animated replay of a run, as GIF (or MP4 with ffmpeg)."""

from __future__ import annotations

import argparse
from pathlib import Path

from selfnav.cli.args import positive_int, run_file


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "animate",
        help="write an animated replay of a run (GIF, or MP4 with ffmpeg)",
        description="Replay a run (a directory with run.npz and world.json, as `selfnav demo` "
        "writes) frame by frame: the robot, its scan, the 2x67 image and the decision.",
    )
    p.add_argument("run", type=Path, metavar="RUN", help="run directory (run.npz, world.json)")
    p.add_argument("--out", type=Path, required=True, help="output .gif or .mp4")
    p.add_argument("--world", type=Path, metavar="W.json", help="world (default RUN/world.json)")
    p.add_argument("--every", type=positive_int, default=1, help="draw every N-th decision")
    p.add_argument("--max-frames", type=positive_int, default=300, help="at most this many")
    p.add_argument("--fps", type=positive_int, default=8, help="frames per second (8)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from selfnav.evaluation.rollout import Trajectory
    from selfnav.sim.world import World
    from selfnav.viz.animation import animate_run

    source = run_file(args.run)
    world_path = args.world or source.parent / "world.json"
    trajectory = Trajectory.load(source)
    out = animate_run(
        trajectory, World.load(world_path), args.out, args.every, args.max_frames, args.fps
    )
    print(f"wrote {out}")
    return 0
