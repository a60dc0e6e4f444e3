"""Branching labeller speed: labelled states/s at horizon H, 1 and 2 threads.

States are uniform free poses with uniform yaws on the default arena (seed 0),
or on one generated world of ``--kind``; each is labelled with all three moves
(safe, progress, best sequence), and with ``--safety-horizons`` also searched
that deep for safety. Every figure is the best of ``--repeats`` runs after a
warm-up call (numba JIT).

    .venv/bin/python benchmarks/bench_label.py              # H = 5, 20,000 states
    .venv/bin/python benchmarks/bench_label.py --horizons 3 5 7
    .venv/bin/python benchmarks/bench_label.py --kind office --horizons 7 --safety-horizons 14
"""

from __future__ import annotations

import argparse
import json
import time

import numba
import numpy as np

from selfnav import World
from selfnav.sim import layouts
from selfnav.sim.branching import BranchingLabeller
from selfnav.sim.compiled import Arena


def free_poses(world: World, n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        x, y = rng.uniform(0, world.width), rng.uniform(0, world.length)
        if world.is_free((x, y)):
            out.append((x, y, rng.uniform(-np.pi, np.pi)))
    return np.array(out)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--states", type=int, default=20_000)
    parser.add_argument("--horizons", type=int, nargs="+", default=[5])
    parser.add_argument(
        "--safety-horizons", type=int, nargs="+", default=[], help="also these S >= H"
    )
    parser.add_argument("--kind", choices=layouts.KINDS, default="arena")
    parser.add_argument("--world-seed", type=int, default=0)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    world = layouts.generate(args.kind, args.world_seed)
    arena = Arena.build(world)
    poses = free_poses(world, args.states)
    rows = []
    depths = [(h, None) for h in args.horizons]
    depths += [(h, s) for h in args.horizons for s in args.safety_horizons if s >= h]
    for threads in (1, 2):
        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
        for horizon, safety in depths:
            labeller = BranchingLabeller(arena, horizon, safety)
            labeller.label(poses[:10])
            best = 0.0
            for _ in range(args.repeats):
                started = time.perf_counter()
                labels = labeller.label(poses)
                best = max(best, len(poses) / (time.perf_counter() - started))
            rows.append(
                {
                    "threads": threads,
                    "kind": args.kind,
                    "horizon": horizon,
                    "safety_horizon": labeller.safety_horizon,
                    "states_per_s": round(best),
                    "safe_share": labels.safe.mean(axis=0).round(3).tolist(),
                }
            )
            print(json.dumps(rows[-1]))


if __name__ == "__main__":
    main()
