"""``selfnav world``: generate the paper's arena, or check a world file; draw Figure A1."""

from __future__ import annotations

import argparse
from pathlib import Path

from selfnav.sim.world import World


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "world",
        help="generate a seeded arena or validate a world file",
        description="Generate the paper's 20 x 100 m arena from a seed (--seed, --out), or "
        "validate an existing selfnav-world/1 file (--check). Either can draw it (--png).",
    )
    mode = p.add_mutually_exclusive_group(required=True)
    mode.add_argument("--out", type=Path, help="where to write the generated world JSON")
    mode.add_argument("--check", type=Path, metavar="W.json", help="validate this world file")
    p.add_argument("--seed", type=int, default=0, help="generator seed (default 0)")
    p.add_argument("--rotated", action="store_true", help="give boxes random yaws")
    p.add_argument("--png", type=Path, help="also draw the arena (the paper's Figure A1)")
    p.add_argument("--tiles", action="store_true", help="draw the 0.5 m floor tiles")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.check:
        world = World.load(args.check)
        print(
            f"{args.check}: valid selfnav-world/1, {world.width:g} x {world.length:g} m, "
            f"{len(world.boxes)} boxes, {len(world.start_zones)} start zones, "
            f"id {world.world_id}"
        )
    else:
        world = World.generate(seed=args.seed, rotated=args.rotated)
        args.out.parent.mkdir(parents=True, exist_ok=True)
        world.save(args.out)
        print(f"wrote {args.out}: {len(world.boxes)} boxes, id {world.world_id}")
    if args.png:
        from selfnav.viz.plots import arena_figure, save_png

        save_png(arena_figure(world, tiles=args.tiles), args.png)
        print(f"wrote {args.png}")
    return 0
