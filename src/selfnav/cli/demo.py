"""``selfnav demo``: the main job on the default arena, for now.

Makes the default world, drives the greedy controller for a few hundred
decisions under the paper's reset rules, and writes pictures of the arena, the
path and the last scan.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from selfnav import atomic
from selfnav.cli.args import positive_int
from selfnav.controllers import GreedyController
from selfnav.evaluation.rollout import drive
from selfnav.sim.simulator import Simulator
from selfnav.sim.world import World


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "demo",
        help="drive a simple controller on the default arena and draw it",
        description="Generate the default arena (or load --world), drive the greedy lidar "
        "controller for --decisions moves with the paper's resets, and write world.json, "
        "run.npz (the run, for replay and bag export), arena.png (Figure A1 with the path), "
        "scan.png (Figure 2) and summary.json to --out.",
    )
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.add_argument("--seed", type=int, default=0, help="world and run seed (default 0)")
    p.add_argument("--world", type=Path, metavar="W.json", help="use this world instead")
    p.add_argument("--decisions", type=positive_int, default=300, help="moves to make (300)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from selfnav.viz.plots import arena_figure, save_png, scan_figure

    world = World.load(args.world) if args.world else World.generate(seed=args.seed)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    world.save(out / "world.json")
    sim = Simulator(world, seed=args.seed)
    run_ = drive(sim, GreedyController(), args.decisions, progress=True, desc="greedy controller")
    summary = {
        "world_id": world.world_id,
        "decisions": args.decisions,
        "collisions": int(run_.collided.sum()),
        "goal_arrivals": int(run_.reached_goal.sum()),
        "path_length_m": round(float(run_.path_length_m.sum()), 3),
        "northward_m": round(float((run_.ends[:, 1] - run_.starts[:, 1]).sum()), 3),
    }
    atomic.write_json(out / "summary.json", summary)
    run_.save(out / "run.npz")
    save_png(
        arena_figure(
            world,
            tiles=True,
            path=run_.path_pieces(),
            title=f"greedy controller, {args.decisions} decisions",
        ),
        out / "arena.png",
    )
    save_png(scan_figure(world, sim.pose, sim.scan(), sim.bearing_deg), out / "scan.png")
    print(json.dumps(summary))
    print(f"wrote {out}/world.json, run.npz, arena.png, scan.png, summary.json")
    return 0
