"""``selfnav collect``: self-supervised or expert data collection into Parquet shards."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from selfnav.cli.args import (
    capped_workers,
    check_output_dir,
    config_argument,
    config_from,
    finite,
    non_negative_int,
    output_path,
    positive_int,
)
from selfnav.collection.config import BACKENDS, CollectConfig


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
    config_argument(p, CollectConfig, "mode", help="collector")
    p.add_argument("--good", type=positive_int, required=True, metavar="N", help="good records")
    p.add_argument("--world", type=Path, metavar="W.json", help="world (default: seed-0 arena)")
    config_argument(p, CollectConfig, "seed", type=int)
    p.add_argument("--workers", type=positive_int, default=1, metavar="K", help="processes (1)")
    p.add_argument(
        "--out", type=output_path, required=True, metavar="DIR", help="records directory"
    )
    p.add_argument("--resume", action="store_true", help="finish the job already in --out")
    p.add_argument("--backend", choices=BACKENDS, default="local", help="local or ray")
    p.add_argument("--address", help="Ray cluster address (default: start a local Ray)")
    config_argument(p, CollectConfig, "chunk_good", type=positive_int, metavar="N")
    config_argument(p, CollectConfig, "horizon", type=non_negative_int)
    config_argument(p, CollectConfig, "depth", type=positive_int)
    config_argument(p, CollectConfig, "north_reset", type=non_negative_int, metavar="K")
    config_argument(
        p, CollectConfig, "goal_bearing_deg", "--goal-bearing", type=finite, metavar="DEG"
    )
    config_argument(p, CollectConfig, "realism", help="sensor and motion realism profile")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from selfnav.collection import collect
    from selfnav.sim.world import World

    check_output_dir(args.out)
    config = config_from(args, CollectConfig)
    world = World.load(args.world) if args.world else World.generate(seed=0)
    summary = collect(
        world,
        config,
        args.out,
        workers=capped_workers("collect", args.workers),
        resume=args.resume,
        backend=args.backend,
        progress=not args.quiet,
        address=args.address,
    )
    seconds = max(summary.seconds, 1e-9)
    report = {
        "out": str(summary.out),
        "mode": config.mode,
        **({"realism": config.realism} if config.realism != "none" else {}),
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
