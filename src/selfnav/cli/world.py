"""``selfnav world``: generate the paper's arena, or check a world file; draw Figure A1."""

from __future__ import annotations

import argparse
from pathlib import Path

from selfnav.cli.args import output_path
from selfnav.sim.world import World


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "world",
        help="generate a seeded arena or validate a world file",
        description="Generate the paper's 20 x 100 m arena from a seed (--seed, --out), or "
        "validate an existing selfnav-world/1 file (--check). Either can draw it (--png).",
    )
    mode = p.add_mutually_exclusive_group(required=True)
    mode.add_argument("--out", type=output_path, help="where to write the generated world JSON")
    mode.add_argument("--check", type=Path, metavar="W.json", help="validate this world file")
    p.add_argument("--seed", type=int, default=0, help="generator seed (default 0)")
    p.add_argument("--rotated", action="store_true", help="give boxes random yaws")
    p.add_argument("--png", type=Path, help="also draw the arena (the paper's Figure A1)")
    p.add_argument("--tiles", action="store_true", help="draw the 0.5 m floor tiles")
    p.set_defaults(func=run)


def check(path: Path) -> World:
    """Validate a world file for form, then for use: the bumper in each start zone, and a
    way through free space to the goal end (goal bearing 0). Prints a report; raises on
    the first problem."""
    from selfnav.sim.shapes import WorldError
    from selfnav.sim.usability import goal_reachable, zone_problems

    world = World.load(path)
    print(
        f"{path}: valid selfnav-world/1, {world.width:g} x {world.length:g} m, "
        f"{len(world.boxes)} boxes, {len(world.start_zones)} start zones, "
        f"id {world.world_id}"
    )
    problems = zone_problems(world)
    for problem in problems:
        print(f"{path}: {problem}")
    if problems:
        raise WorldError(f"{path}: not usable: {problems[0]}")
    print(f"{path}: the robot's bumper fits in all {len(world.start_zones)} start zones")
    if not goal_reachable(world):
        raise WorldError(
            f"{path}: not usable: no way through free space from the start zones to the goal end"
        )
    print(f"{path}: the goal end (north) is reachable from the start zones")
    return world


def run(args: argparse.Namespace) -> int:
    if args.check:
        world = check(args.check)
    else:
        if args.out.is_dir():
            raise ValueError(f"--out {args.out}: is a directory; give the world file's name")
        world = World.generate(seed=args.seed, rotated=args.rotated)
        args.out.parent.mkdir(parents=True, exist_ok=True)
        world.save(args.out)
        print(f"wrote {args.out}: {len(world.boxes)} boxes, id {world.world_id}")
    if args.png:
        from selfnav.viz.plots import arena_figure, save_png

        save_png(arena_figure(world, tiles=args.tiles), args.png)
        print(f"wrote {args.png}")
    return 0
