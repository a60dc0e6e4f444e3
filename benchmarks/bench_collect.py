"""Collection speed and memory: good decisions/s (1 and 2 workers), the expert's rate, peak RSS.

Every figure is end to end through :func:`selfnav.collection.collect`:
walking, scanning the kept poses, building the tables and writing the Parquet
shards. The memory run drives one worker in-process for at least
``--memory-decisions`` decisions and samples the resident set after every
chunk, so a leak would show as growth from the first chunk to the last. The
expert is also scored over 9,999 decisions on the default arena (SPEC section 9).

    .venv/bin/python benchmarks/bench_collect.py            # the issue's figures
    .venv/bin/python benchmarks/bench_collect.py --good 50000 --memory-decisions 0 --quick
"""

from __future__ import annotations

import argparse
import json
import resource
import shutil
import tempfile
import time
from pathlib import Path

from selfnav import Simulator, World
from selfnav.collection import CollectConfig, collect


def rss_mb() -> float:
    """Current resident set of this process, MiB."""
    with open("/proc/self/statm") as f:
        pages = int(f.read().split()[1])
    return pages * resource.getpagesize() / 2**20


def disk_mb(path: Path) -> float:
    return sum(p.stat().st_size for p in path.iterdir()) / 2**20


def time_job(world: World, config: CollectConfig, workers: int, root: Path) -> dict:
    out = root / f"{config.mode}-{workers}"
    started = time.perf_counter()
    summary = collect(world, config, out, workers=workers)
    seconds = time.perf_counter() - started
    result = {
        "mode": config.mode,
        "workers": workers,
        "good": summary.good,
        "records": summary.records,
        "decisions": summary.counts.get("decisions", 0),
        "seconds": round(seconds, 2),
        "good_per_s": round(summary.good / seconds, 1),
        "decisions_per_s": round(summary.counts.get("decisions", 0) / seconds, 1),
        "disk_mb": round(disk_mb(out), 1),
    }
    shutil.rmtree(out)
    return result


def memory_run(world: World, decisions: int, root: Path) -> dict:
    """One in-process worker for ``decisions`` decisions; RSS sampled after every chunk."""
    # About 1.9 decisions per good record on the default arena; aim a little over.
    good = int(decisions / 1.85)
    config = CollectConfig(good=good, chunk_good=20_000)
    samples: list[float] = []
    out = root / "memory"
    summary = collect(world, config, out, on_chunk=lambda _: samples.append(rss_mb()))
    shutil.rmtree(out)
    return {
        "decisions": summary.counts["decisions"],
        "good": summary.good,
        "chunks": len(samples),
        "rss_mb_first_chunk": round(samples[0], 1),
        "rss_mb_middle_chunk": round(samples[len(samples) // 2], 1),
        "rss_mb_last_chunk": round(samples[-1], 1),
        "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
        "seconds": round(summary.seconds, 1),
    }


def expert_score(world: World, decisions: int = 9_999) -> dict:
    """The expert under the paper's evaluation protocol, SPEC section 9 figures."""
    from selfnav.controllers.expert import ExpertController
    from selfnav.evaluation.metrics import run_metrics
    from selfnav.evaluation.rollout import drive

    sim = Simulator(world, seed=0)
    started = time.perf_counter()
    run = drive(sim, ExpertController(sim, depth=4), decisions)
    seconds = time.perf_counter() - started
    m = run_metrics(run)
    return {
        "decisions": decisions,
        "direction": round(m.direction, 4),
        "north_time": round(m.north_time, 4),
        "collision_avoidance": round(m.collision_avoidance, 5),
        "collisions": m.collisions,
        "goal_arrivals": m.goal_arrivals,
        "decisions_per_s": round(decisions / seconds, 1),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--good", type=int, default=500_000, help="unsupervised good records")
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--expert-good", type=int, default=20_000)
    parser.add_argument("--memory-decisions", type=int, default=2_000_000, help="0 skips it")
    parser.add_argument("--no-score", action="store_true", help="skip the 9,999-decision score")
    parser.add_argument("--tmp", type=Path, help="scratch directory (default: system temp)")
    args = parser.parse_args()

    world = World.generate(seed=0)
    # Compile (or load the numba cache) before any clock starts.
    with tempfile.TemporaryDirectory(dir=args.tmp) as warm:
        collect(world, CollectConfig(good=100, chunk_good=100), Path(warm) / "u")
        collect(world, CollectConfig(mode="expert", good=20, chunk_good=20), Path(warm) / "e")

    results: dict = {"world_id": world.world_id, "unsupervised": [], "expert": []}
    with tempfile.TemporaryDirectory(dir=args.tmp) as tmp:
        root = Path(tmp)
        for k in args.workers:
            r = time_job(world, CollectConfig(good=args.good), k, root)
            results["unsupervised"].append(r)
            print(json.dumps(r), flush=True)
        for k in args.workers:
            config = CollectConfig(mode="expert", good=args.expert_good, chunk_good=2_000)
            r = time_job(world, config, k, root)
            results["expert"].append(r)
            print(json.dumps(r), flush=True)
        if not args.no_score:
            results["expert_score"] = expert_score(world)
            print(json.dumps({"expert_score": results["expert_score"]}), flush=True)
        if args.memory_decisions > 0:
            results["memory"] = memory_run(world, args.memory_decisions, root)
            print(json.dumps({"memory": results["memory"]}), flush=True)
    print(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
