"""How far scan skew moves the ranges, and how much de-skewing from odometry takes back.

Poses and arrival commands come from a real unsupervised walk on the default arena
(the paper's moves: 0.45 m and up to 20.4 deg per 3.2 s decision); each pose is
scanned exactly, skewed (URG-04LX: 100 ms per scan), and skewed then de-skewed from
the commanded motion. Printed: the mean and 95th-percentile absolute range change
over beams finite in all three, for the paper's speed and for a robot ``--fast``
times quicker (the same arcs driven in a ``--fast``-th of the time).

    PYTHONPATH=src .venv/bin/python benchmarks/bench_skew.py [--records 3000] [--fast 10]
"""

from __future__ import annotations

import argparse

import numpy as np

from selfnav import World
from selfnav.collection.config import chunk_rng
from selfnav.collection.unsupervised import UnsupervisedWalker
from selfnav.sim.compiled import Arena
from selfnav.sim.lidar import Lidar
from selfnav.sim.skew import deskew, skewed_scans

SCAN_TIME_S = 0.1


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--records", type=int, default=3000)
    parser.add_argument("--fast", type=float, default=10.0)
    args = parser.parse_args()
    world = World.generate(seed=0)
    arena = Arena.build(world)
    raw = UnsupervisedWalker(arena, chunk_rng(0, 0)).run(args.records)
    moving = raw.arrivals.any(axis=1)
    poses, motion = raw.poses[moving], raw.arrivals[moving]
    lidar = Lidar(world.obstacles)
    exact = lidar.scan_many(poses)
    speeds = (("paper speed", arena.period_s), (f"x{args.fast:g} fast", arena.period_s / args.fast))
    for label, period in speeds:
        skewed = skewed_scans(lidar, poses, motion, SCAN_TIME_S, period)
        fixed = np.array(
            [
                deskew(row.copy(), lidar.config, (m[0], m[1]), SCAN_TIME_S, period)
                for row, m in zip(skewed, motion, strict=True)
            ]
        )
        seen = np.isfinite(exact) & np.isfinite(skewed) & np.isfinite(fixed)
        before, after = (1000 * np.abs(s[seen] - exact[seen]) for s in (skewed, fixed))
        speed = arena.moves[:, 0].max() / period
        print(
            f"{label:<12} {speed:.2f} m/s, {len(poses)} scans: skew mean "
            f"{before.mean():.2f} mm, p95 {np.percentile(before, 95):.2f} mm; de-skewed mean "
            f"{after.mean():.2f} mm, p95 {np.percentile(after, 95):.2f} mm"
        )


if __name__ == "__main__":
    main()
