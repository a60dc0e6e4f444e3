"""What realism costs collection: good records/s per profile, the perfect robot beside it.

End to end through :func:`selfnav.collection.collect` (walk, scan the kept poses,
build the tables, write the shards), one worker, in one process, profiles
interleaved round by round so a change in the machine's load hits them alike.
Each figure is the median over ``--repeats`` rounds, wall and CPU time
(``time.process_time``); kernels are compiled by a warm-up job first.

    PYTHONPATH=src .venv/bin/python benchmarks/bench_realism.py --good 50000 --repeats 5
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import tempfile
import time
from pathlib import Path

from selfnav import World
from selfnav.collection import CollectConfig, collect
from selfnav.sim.realism import PROFILES


def one(world: World, config: CollectConfig, out: Path) -> tuple[float, float]:
    wall, cpu = time.perf_counter(), time.process_time()
    collect(world, config, out)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    shutil.rmtree(out)
    return wall, cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--good", type=int, default=50_000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--mode", default="unsupervised", choices=("unsupervised", "expert"))
    args = parser.parse_args()
    world = World.generate(seed=0)
    root = Path(tempfile.mkdtemp(prefix="bench-realism-"))
    times: dict[str, list[tuple[float, float]]] = {p: [] for p in PROFILES}
    for p in PROFILES:  # warm-up: compile every kernel
        one(world, CollectConfig(mode=args.mode, good=2000, realism=p), root / "warm")
    for _ in range(args.repeats):
        for p in PROFILES:
            config = CollectConfig(mode=args.mode, good=args.good, realism=p, seed=1)
            times[p].append(one(world, config, root / p))
    shutil.rmtree(root, ignore_errors=True)
    base_wall = statistics.median(t[0] for t in times["none"])
    base_cpu = statistics.median(t[1] for t in times["none"])
    result = {
        "mode": args.mode,
        "good": args.good,
        "repeats": args.repeats,
        "load_average": os.getloadavg(),
    }
    for p in PROFILES:
        wall = statistics.median(t[0] for t in times[p])
        cpu = statistics.median(t[1] for t in times[p])
        result[p] = {
            "good_per_s_wall": round(args.good / wall, 1),
            "good_per_s_cpu": round(args.good / cpu, 1),
            "cost_wall_pct": round(100 * (1 - base_wall / wall), 1),
            "cost_cpu_pct": round(100 * (1 - base_cpu / cpu), 1),
        }
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
