"""Small record sets in the collector's Parquet format, made here without the collector.

Poses are drawn uniformly over free space in a world, every decision is tried
from each pose, and a move is labelled good when it does not collide: a cheap
stand-in for the collector's H = 5 rule, enough to exercise datasets and training.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa

from selfnav import Simulator, World
from selfnav.data import dataset, records
from selfnav.frames import yaw_to_bearing_deg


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
    return records.decision_table(
        np.tile(scans, (3, 1)),
        np.tile(poses, (3, 1)),
        np.tile(bearings, 3),
        np.repeat([1, 2, 3], n),
        ~np.concatenate(hits),
        goal_bearing_deg=0.0,
        source=source,
        world_id=world.world_id,
        seed=seed,
        episodes=np.zeros(3 * n, dtype=np.int64),
        steps=np.tile(np.arange(n), 3),
    )


def write_records(directory: Path, table: pa.Table, shards: int = 2) -> Path:
    """Write ``table`` as Parquet shards in ``directory``, listed in its manifest."""
    bounds = np.linspace(0, len(table), shards + 1).astype(int)
    for k in range(shards):
        part = table.slice(bounds[k], bounds[k + 1] - bounds[k])
        dataset.append_shard(directory, part, f"part-{k:05d}")
    return directory
