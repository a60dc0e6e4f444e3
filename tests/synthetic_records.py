"""Small record sets in the collector's Parquet format, made here without the collector.

Poses are drawn uniformly over free space in a world, every decision is tried
from each pose, and a move is labelled good when it does not collide: a cheap
stand-in for the collector's H = 5 rule, enough to exercise datasets and training.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa

from selfnav import Simulator, World, records
from selfnav.frames import sector_of, yaw_to_bearing_deg


def make_records(
    n_poses: int = 300, seed: int = 0, world: World | None = None, source: str = "unsupervised"
) -> pa.Table:
    """A table with 3 records (one per decision) for each of ``n_poses`` random free poses."""
    world = world or World.generate(seed=0)
    sim = Simulator(world, seed=seed)
    rng = np.random.default_rng(seed)
    poses = []
    while len(poses) < n_poses:
        p = (rng.uniform(0, world.width), rng.uniform(0, world.length), rng.uniform(-np.pi, np.pi))
        if world.is_free(p[:2], 0.35):
            poses.append(p)
    poses = np.array(poses)
    scans = sim.scan_many(poses).astype(np.float32)
    bearings = yaw_to_bearing_deg(poses[:, 2])
    n = len(poses)
    hits = [sim.step_many(poses, np.full(n, d))[1] for d in (1, 2, 3)]
    return records.make_table(
        {
            "ranges": np.tile(scans, (3, 1)),
            "x": np.tile(poses[:, 0], 3),
            "y": np.tile(poses[:, 1], 3),
            "yaw": np.tile(poses[:, 2], 3),
            "bearing_deg": np.tile(bearings, 3),
            "goal_bearing_deg": 0.0,
            "sector": [sector_of(b).value for b in bearings] * 3,
            "decision": [name for name in records.DECISIONS for _ in range(n)],
            "label": np.where(np.concatenate(hits), "bad", "good").tolist(),
            "source": source,
            "world_id": world.world_id,
            "seed": np.full(3 * n, seed),
            "episode": np.zeros(3 * n, dtype=np.int64),
            "step": np.tile(np.arange(n), 3),
        }
    )


def write_records(directory: Path, table: pa.Table, shards: int = 2) -> Path:
    """Write ``table`` as Parquet shards in ``directory``."""
    directory.mkdir(parents=True, exist_ok=True)
    bounds = np.linspace(0, len(table), shards + 1).astype(int)
    for k in range(shards):
        part = table.slice(bounds[k], bounds[k + 1] - bounds[k])
        records.write_shard(directory, part, f"part-{k:05d}")
    return directory
