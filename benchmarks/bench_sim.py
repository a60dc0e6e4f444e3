"""Simulator speed: scans/s and decisions/s on the default arena, against a naive baseline.

The baseline is a plain numpy ray cast that tests every beam against every
obstacle edge with no culling, timed in the same process on the same poses.
Also reports the numba first-call (compile) cost, in fresh subprocesses.

    .venv/bin/python benchmarks/bench_sim.py [--repeats 5]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

import selfnav
from selfnav.sim.lidar import LidarConfig


def naive_scan(pose: np.ndarray, polygons: np.ndarray, angles: np.ndarray, max_range: float):
    """Every beam against every edge, vectorised numpy, no culling."""
    a = polygons.reshape(-1, 2)
    b = np.roll(polygons, -1, axis=1).reshape(-1, 2)
    e = b - a
    w = a - pose[:2]
    d = np.stack([np.cos(pose[2] + angles), np.sin(pose[2] + angles)], axis=1)
    denom = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[None, :, 0] * e[None, :, 1] - w[None, :, 1] * e[None, :, 0]) / denom
        u = (w[None, :, 0] * d[:, None, 1] - w[None, :, 1] * d[:, None, 0]) / denom
    t = np.where((u >= 0) & (u <= 1) & (t > 0), t, np.inf).min(axis=1)
    return np.where(t > max_range, np.inf, t)


def free_poses(world: selfnav.World, n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    poses = []
    while len(poses) < n:
        x, y = rng.uniform(0.5, world.width - 0.5), rng.uniform(0.5, world.length - 0.5)
        if world.is_free((x, y)):
            poses.append((x, y, rng.uniform(-np.pi, np.pi)))
    return np.array(poses)


def rate(fn, count: int, repeats: int) -> float:
    """Median items/s over ``repeats`` timed calls of ``fn`` (each handles ``count`` items)."""
    fn()  # warm
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return count / statistics.median(times)


FIRST_CALL = """
import time; t0 = time.perf_counter()
import selfnav
w = selfnav.World.generate(seed=0); t1 = time.perf_counter()
s = selfnav.Simulator(w, seed=0); s.scan(); s.step(1); s.step_many([[10, 2, 1.5]], [2])
s.scan_many([[10, 2, 1.5]]); t2 = time.perf_counter()
s.scan(); s.step(1); t3 = time.perf_counter()
print(f"{t1 - t0:.3f} {t2 - t1:.3f} {(t3 - t2) * 1e3:.3f}")
"""


def first_call_cost(cache_dir: str) -> list[float]:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    out = subprocess.run(
        [sys.executable, "-c", FIRST_CALL], env=env, capture_output=True, text=True, check=True
    ).stdout.split()
    return [float(v) for v in out]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--poses", type=int, default=20_000)
    args = parser.parse_args()

    world = selfnav.World.generate(seed=0)
    sim = selfnav.Simulator(world, seed=0)
    poses = free_poses(world, args.poses)
    cfg = LidarConfig()
    polygons, angles = world.obstacles.polygons, cfg.angles()

    # Correctness first: the compiled caster equals the naive one.
    fast = sim.scan_many(poses[:200])
    slow = np.array([naive_scan(p, polygons, angles, cfg.max_range_m) for p in poses[:200]])
    both = np.isfinite(fast) & np.isfinite(slow)
    assert (np.isfinite(fast) == np.isfinite(slow)).all(), "hit/miss pattern differs"
    max_diff = float(np.abs(fast[both] - slow[both]).max())

    n_naive = 100
    naive = rate(
        lambda: [naive_scan(p, polygons, angles, cfg.max_range_m) for p in poses[:n_naive]],
        n_naive,
        args.repeats,
    )
    lidar = sim.lidar

    def single_scans():
        for p in poses:
            lidar.scan(p[0], p[1], p[2])

    scans_single = rate(single_scans, len(poses), args.repeats)
    scans_batch = rate(lambda: sim.scan_many(poses), len(poses), args.repeats)

    decisions = np.random.default_rng(1).integers(1, 4, len(poses))

    def api_decisions():
        for d in decisions[:5000]:
            r = sim.step(int(d))
            if r.collided or r.reached_goal:
                sim.reset()
            sim.scan()

    dec_api = rate(api_decisions, 5000, args.repeats)

    def batch_decisions():
        ends, _, _ = sim.step_many(poses, decisions)
        sim.scan_many(ends)

    dec_batch = rate(batch_decisions, len(poses), args.repeats)

    with tempfile.TemporaryDirectory() as cache:
        cold = first_call_cost(cache)
        warm = first_call_cost(cache)

    print(
        f"default arena: {len(world.boxes)} boxes, {cfg.beams} beams, "
        f"median of {args.repeats} repeats"
    )
    print(f"compiled vs naive ranges: max |diff| {max_diff:.2e} m over 200 scans")
    print(f"{'measure':44s} {'per second':>12s}")
    rows = [
        ("naive numpy scans (baseline)", naive),
        ("scans, one call each (Lidar.scan)", scans_single),
        ("scans, batch (Simulator.scan_many)", scans_batch),
        ("decisions, API loop (step + scan + resets)", dec_api),
        ("decisions, batch (step_many + scan_many)", dec_batch),
    ]
    for name, value in rows:
        print(f"{name:44s} {value:12,.0f}")
    print(
        f"speed-up over naive: scans x{scans_single / naive:,.0f} (single), "
        f"x{scans_batch / naive:,.0f} (batch); decisions x{dec_api / naive:,.0f} (API)"
    )
    print(f"first call, empty numba cache: import+world {cold[0]:.2f} s, JIT {cold[1]:.2f} s")
    print(f"first call, warm numba cache:  import+world {warm[0]:.2f} s, load {warm[1]:.2f} s")


if __name__ == "__main__":
    main()
