"""Scan speed on occupancy-grid maps of ~2,000 obstacles, against two baselines.

Two synthetic 40 x 40 m floors at 5 cm cells are written as map_server PGM + YAML
and read back through ``World.from_map`` (so the reader and the cell merging are
what builds them):

* ``building``: rooms with doors, furniture, and walls with the one-cell jags a
  SLAM-built map has (2,000 obstacles after merging);
* ``clutter``: the same rooms with 1,500 random blocks strewn in them.

Baselines, timed in the same process on the same free poses: the naive numpy cast
(every beam against every edge, as in ``bench_sim.py``) and the per-polygon compiled
caster without the grid index (``cast_scan``, what ``Lidar`` used before).

    .venv/bin/python benchmarks/bench_maps.py [--repeats 5] [--poses 5000]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
from bench_sim import free_poses, naive_scan, rate
from PIL import Image

import selfnav
from selfnav.sim.lidar import Lidar, cast_scan

RES = 0.05


def floor(seed: int, jag: float, clutter: int) -> np.ndarray:
    """Solid cells (rows, cols), row 0 at the image top: 6 x 5 m rooms, doors, furniture."""
    rng = np.random.default_rng(seed)
    rows = cols = 800
    room_x, room_y, wall, door = 120, 100, 3, 20
    g = np.zeros((rows, cols), bool)
    g[:wall], g[-wall:], g[:, :wall], g[:, -wall:] = True, True, True, True
    for j in range(room_y, rows - wall, room_y):
        g[j : j + wall] = True
        for i in range(0, cols, room_x):
            d = i + rng.integers(10, room_x - door - 10)
            g[j : j + wall, d : d + door] = False
    for i in range(room_x, cols - wall, room_x):
        g[:, i : i + wall] = True
        for j in range(0, rows, room_y):
            d = j + rng.integers(10, room_y - door - 10)
            g[d : d + door, i : i + wall] = False
    for j in range(0, rows - room_y + 1, room_y):
        for i in range(0, cols - room_x + 1, room_x):
            for _ in range(3):
                w, h = rng.integers(8, 30, 2)
                x = i + rng.integers(wall + 12, room_x - w - 12)
                y = j + rng.integers(wall + 12, room_y - h - 12)
                g[y : y + h, x : x + w] = True
    for _ in range(clutter):
        i, j = rng.integers(5, cols - 20, 2)
        w, h = rng.integers(2, 12, 2)
        g[j : j + h, i : i + w] = True
    edge = np.zeros_like(g)
    edge[1:] |= g[:-1]
    edge[:-1] |= g[1:]
    edge[:, 1:] |= g[:, :-1]
    edge[:, :-1] |= g[:, 1:]
    g |= edge & ~g & (rng.random(g.shape) < jag)
    g[690:790, 10:110] = False  # the start corner
    return g


def map_world(folder: Path, name: str, solid: np.ndarray) -> selfnav.World:
    Image.fromarray(np.where(solid, 0, 254).astype(np.uint8), mode="L").save(folder / f"{name}.pgm")
    (folder / f"{name}.yaml").write_text(
        f"image: {name}.pgm\nresolution: {RES}\norigin: [0.0, 0.0, 0.0]\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\nstart_zones: [[2.5, 2.5, 0.5]]\n"
    )
    return selfnav.World.from_map(folder / f"{name}.yaml")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--poses", type=int, default=5000)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        worlds = {
            "building": map_world(Path(tmp), "building", floor(0, jag=0.05, clutter=0)),
            "clutter": map_world(Path(tmp), "clutter", floor(0, jag=0.0, clutter=1500)),
        }
    print(
        f"{'map':<10}{'obstacles':>10}{'naive':>9}{'per-polygon':>13}{'scan()':>10}{'scan_many':>11}"
        f"{'scan_many CPU':>15}"
    )
    for name, world in worlds.items():
        measure(name, world, args.poses, args.repeats)


def measure(name: str, world: selfnav.World, n_poses: int, repeats: int) -> None:
    """Print one map's row: scans/s of the naive cast, the per-polygon caster, and Lidar."""
    lidar = Lidar(world.obstacles)
    poses = free_poses(world, n_poses, seed=1)
    angles = lidar.config.angles()
    few, some = poses[:20], poses[:1000]
    polygons = world.obstacles.polygons
    out = np.empty(lidar.config.beams)
    plain = lidar._args()[:9]

    def per_polygon():
        for p in some:
            cast_scan(p[0], p[1], p[2], *plain, out)

    def cpu_rate() -> float:
        """scan_many in CPU time (``time.process_time``): what the machine's load hides."""
        times = []
        for _ in range(repeats):
            t0 = time.process_time()
            lidar.scan_many(poses)
            times.append(time.process_time() - t0)
        return len(poses) / statistics.median(times)

    def identical() -> bool:
        """The indexed ranges equal the per-polygon caster's, bit for bit."""
        batch = lidar.scan_many(some)
        for p, row in zip(some, batch, strict=True):
            cast_scan(p[0], p[1], p[2], *plain, out)
            if not np.array_equal(out, row, equal_nan=True):
                return False
        return True

    def single():
        for p in some:
            lidar.scan(p[0], p[1], p[2])

    naive = rate(lambda: [naive_scan(p, polygons, angles, 5.6) for p in few], len(few), 3)
    per = rate(per_polygon, len(some), repeats)
    one = rate(single, len(some), repeats)
    batch = rate(lambda: lidar.scan_many(poses), len(poses), repeats)
    cpu = cpu_rate()
    gap = max(
        float(np.nanmax(np.abs(np.where(np.isinf(a), 0, a) - np.where(np.isinf(b), 0, b))))
        for a, b in ((lidar.scan(*p), naive_scan(p, polygons, angles, 5.6)) for p in few)
    )
    print(
        f"{name:<10}{len(world.boxes):>10}{naive:>9.0f}{per:>13.0f}{one:>10.0f}{batch:>11.0f}"
        f"{cpu:>15.0f}   largest difference from naive {gap:.1e} m; x{batch / naive:.0f} over "
        f"naive, x{batch / per:.1f} over per-polygon; bit for bit as per-polygon: {identical()}"
    )


if __name__ == "__main__":
    main()
