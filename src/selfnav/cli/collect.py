"""``selfnav collect``: self-supervised or expert data collection into Parquet shards."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from selfnav.cli.args import finite, positive_int


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "collect",
        help="collect labelled decisions (the paper's random walk, or the expert)",
        description="Collect --good good decisions in a world, by the paper's unsupervised "
        "rules (--mode unsupervised) or with the privileged expert under the supervised "
        "protocol (--mode expert), into Parquet shards under --out. The same --seed and "
        "--good give the same records whatever --workers and --backend; --resume finishes "
        "an interrupted job exactly.",
    )
    p.add_argument(
        "--mode", choices=("unsupervised", "expert"), default="unsupervised", help="collector"
    )
    p.add_argument("--good", type=positive_int, required=True, metavar="N", help="good records")
    p.add_argument("--world", type=Path, metavar="W.json", help="world (default: seed-0 arena)")
    p.add_argument("--seed", type=int, default=0, help="job seed, >= 0 (default 0)")
    p.add_argument("--workers", type=positive_int, default=1, metavar="K", help="processes (1)")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="records directory")
    p.add_argument("--resume", action="store_true", help="finish the job already in --out")
    p.add_argument("--backend", choices=("local", "ray"), default="local", help="local or ray")
    p.add_argument("--address", help="Ray cluster address (default: start a local Ray)")
    p.add_argument(
        "--chunk-good",
        type=positive_int,
        default=10_000,
        metavar="N",
        help="good records per chunk and shard (10000); part of the job's identity",
    )
    p.add_argument("--horizon", type=int, default=5, help="unsupervised: horizon H (5)")
    p.add_argument("--depth", type=positive_int, default=4, help="expert: look-ahead depth (4)")
    p.add_argument(
        "--north-reset",
        type=int,
        default=5,
        metavar="K",
        help="expert: reset after K consecutive decisions in sector N (5; 0 never)",
    )
    p.add_argument(
        "--goal-bearing", type=finite, default=0.0, metavar="DEG", help="goal bearing (0)"
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from selfnav.collection.job import CollectConfig, collect
    from selfnav.sim.world import World

    config = CollectConfig(
        mode=args.mode,
        good=args.good,
        seed=args.seed,
        chunk_good=args.chunk_good,
        horizon=args.horizon,
        depth=args.depth,
        north_reset=args.north_reset,
        goal_bearing_deg=args.goal_bearing,
    )
    world = World.load(args.world) if args.world else World.generate(seed=0)
    summary = collect(
        world,
        config,
        args.out,
        workers=args.workers,
        resume=args.resume,
        backend=args.backend,
        progress=not args.quiet,
        address=args.address,
    )
    seconds = max(summary.seconds, 1e-9)
    report = {
        "out": str(summary.out),
        "mode": config.mode,
        "world_id": world.world_id,
        "good": summary.good,
        "records": summary.records,
        "chunks": summary.chunks,
        "resumed_chunks": summary.resumed,
        "seconds": round(summary.seconds, 2),
        "good_per_s": round(summary.new_good / seconds, 1),
        "decisions_per_s": round(summary.new_decisions / seconds, 1),
        **summary.counts,
        "folders": summary.folders,
    }
    print(json.dumps(report))
    return 0
