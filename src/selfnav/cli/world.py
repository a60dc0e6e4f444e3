"""``selfnav world``: generate a layout, build a world from a building's map, or check a
world file; draw it (Figure A1 for the paper's arena)."""

from __future__ import annotations

import argparse
import dataclasses
import math
from pathlib import Path

from selfnav.cli.args import output_path
from selfnav.sim.world import World


def zone(text: str) -> tuple[float, float, float | None]:
    """``X,Y`` or ``X,Y,R`` in metres (R: radius; None takes the default)."""
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) not in (2, 3) or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"expected X,Y or X,Y,R in metres, got {text!r}")
    if len(values) == 3 and values[2] <= 0:
        raise argparse.ArgumentTypeError(f"radius R must be > 0, got {text!r}")
    return values[0], values[1], values[2] if len(values) == 3 else None


def register(sub: argparse._SubParsersAction) -> None:
    from selfnav.sim import layouts, maps

    p = sub.add_parser(
        "world",
        help="generate a layout, read a building's map, or validate a world file",
        description="Generate a seeded world (--kind, --seed, --out; the paper's 20 x 100 m "
        "arena by default), build one from a ROS map_server map (--from-map map.yaml --out), "
        "or validate an existing world file (--check). Any of them can draw it (--png). "
        "Map coordinates (--start, --goal, the YAML's start_zones and goal keys) are in the "
        "map's frame, as rviz shows them.",
    )
    mode = p.add_mutually_exclusive_group(required=True)
    mode.add_argument("--out", type=output_path, help="where to write the world JSON")
    mode.add_argument("--check", type=Path, metavar="W.json", help="validate this world file")
    p.add_argument("--seed", type=int, default=0, help="generator seed (default 0)")
    p.add_argument(
        "--kind",
        choices=layouts.KINDS,
        default="arena",
        help="layout to generate (default: arena, the paper's)",
    )
    p.add_argument("--rotated", action="store_true", help="arena: give boxes random yaws")
    p.add_argument("--from-map", type=Path, metavar="MAP.yaml", help="a map_server YAML file")
    p.add_argument(
        "--start",
        type=zone,
        action="append",
        metavar="X,Y[,R]",
        help=f"map: a start zone (repeatable; R default {maps.DEFAULT_START_RADIUS_M:g} m)",
    )
    p.add_argument(
        "--goal",
        type=zone,
        metavar="X,Y[,R]",
        help="the goal point and tolerance, in the map's frame for --from-map, else the "
        f"world's (R default {maps.DEFAULT_GOAL_RADIUS_M:g} m); the robot stops within R of it",
    )
    p.add_argument(
        "--unknown",
        choices=maps.UNKNOWN,
        default="occupied",
        help="map: what cells neither free nor occupied are (default: occupied)",
    )
    p.add_argument(
        "--movers",
        type=int,
        default=0,
        metavar="N",
        help="add N moving obstacles at seeded places and headings (seed --seed)",
    )
    p.add_argument(
        "--mover-speed", type=float, default=0.8, metavar="M_S", help="their speed, m/s (0.8)"
    )
    p.add_argument(
        "--mover-shape",
        choices=("disc", "box", "mixed"),
        default="disc",
        help="people (disc, 0.25 m radius), 0.6 m boxes, or both in turn (default: disc)",
    )
    p.add_argument("--png", type=Path, help="also draw the world (the paper's Figure A1)")
    p.add_argument("--tiles", action="store_true", help="draw the 0.5 m floor tiles")
    p.set_defaults(func=run)


def check(path: Path) -> World:
    """Validate a world file for form, then for use: the bumper in each start zone, and a
    way through free space to the goal end (goal bearing 0). Prints a report; raises on
    the first problem. Doomed starts (:mod:`selfnav.sim.starts`) are reported, not
    refused: the paper's arena has a few."""
    from selfnav.sim.shapes import WorldError
    from selfnav.sim.starts import SAFETY_HORIZON, StartCheck
    from selfnav.sim.usability import goal_point_problem, goal_reachable, zone_problems

    world = World.load(path)
    print(
        f"{path}: valid {world.format}, {world.width:g} x {world.length:g} m, "
        f"{len(world.boxes)} boxes, {len(world.start_zones)} start zones, "
        f"id {world.world_id}"
    )
    problems = zone_problems(world)
    for problem in problems:
        print(f"{path}: {problem}")
    if problems:
        raise WorldError(f"{path}: not usable: {problems[0]}")
    print(f"{path}: the robot's bumper fits in all {len(world.start_zones)} start zones")
    g = world.goal
    no_room = goal_point_problem(world)
    if no_room:
        raise WorldError(f"{path}: not usable: {no_room}")
    target = "the goal end (north)" if g is None else f"the goal point ({g.x:g}, {g.y:g})"
    if not goal_reachable(world):
        raise WorldError(
            f"{path}: not usable: no way through free space from the start zones to {target}"
        )
    if g is not None:
        print(f"{path}: the robot's bumper fits within {g.r:g} m of the goal point")
    print(f"{path}: {target} is reachable from the start zones")
    counts = StartCheck(world).counts()
    for i, (lost, checked) in enumerate(counts):
        if lost:
            print(
                f"{path}: start_zones[{i}]: {lost} of {checked} starts checked are doomed: "
                f"no move survives {SAFETY_HORIZON} more (the robot can neither stop nor turn "
                "on the spot), so a reset there may collide whatever the controller does"
            )
    if not any(lost for lost, _ in counts):
        print(f"{path}: every start zone is fair: none of the starts checked is doomed")
    return world


def with_goal(world: World, raw: tuple[float, float, float | None]) -> World:
    """``world`` with the goal point ``--goal X,Y[,R]`` (world coordinates; validated:
    one inside a box or outside the arena is refused, naming it)."""
    from selfnav.sim import maps
    from selfnav.sim.shapes import Goal

    return dataclasses.replace(world, goal=Goal(*_with_radius(raw, maps.DEFAULT_GOAL_RADIUS_M)))


def _with_radius(raw: tuple[float, float, float | None], default: float):
    return raw[0], raw[1], default if raw[2] is None else raw[2]


def run(args: argparse.Namespace) -> int:
    from selfnav.sim import layouts, maps

    if args.check and args.from_map:
        raise ValueError("--check cannot be combined with --from-map")
    if args.start and not args.from_map:
        raise ValueError("--start applies to --from-map")
    if args.movers and args.check:
        raise ValueError("--movers applies to a world written with --out")
    if args.goal and args.check:
        raise ValueError("--goal applies to a world written with --out")
    if args.check:
        world = check(args.check)
    else:
        if args.out.is_dir():
            raise ValueError(f"--out {args.out}: is a directory; give the world file's name")
        if args.from_map:
            starts = tuple(_with_radius(s, maps.DEFAULT_START_RADIUS_M) for s in args.start or ())
            goal = _with_radius(args.goal, maps.DEFAULT_GOAL_RADIUS_M) if args.goal else None
            world = World.from_map(args.from_map, starts, goal, unknown=args.unknown)
        else:
            options = {"rotated": True} if args.rotated else {}
            if args.rotated and args.kind != "arena":
                raise ValueError("--rotated applies to --kind arena")
            world = layouts.generate(args.kind, args.seed, **options)
            if args.goal:
                world = with_goal(world, args.goal)
        if args.movers:
            from selfnav.sim.movers import scatter

            world = scatter(world, args.movers, args.seed, args.mover_speed, args.mover_shape)
        args.out.parent.mkdir(parents=True, exist_ok=True)
        world.save(args.out)
        print(f"wrote {args.out}: {len(world.boxes)} boxes, id {world.world_id}")
    if args.png:
        from selfnav.viz.plots import arena_figure, save_png

        save_png(arena_figure(world, tiles=args.tiles), args.png)
        print(f"wrote {args.png}")
    return 0
