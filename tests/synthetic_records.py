"""Small record sets in the collector's Parquet format, made here without the collector.

Poses are drawn uniformly over free space in a world, every decision is tried
from each pose, and a move is labelled good when it does not collide: a cheap
stand-in for the collector's H = 5 rule, enough to exercise datasets and training.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from selfnav import Simulator, World
from selfnav.frames import sector_of, yaw_to_bearing_deg

BEAMS = 667
SCHEMA = pa.schema(
    [
        ("ranges", pa.list_(pa.float32(), BEAMS)),
        ("x", pa.float64()),
        ("y", pa.float64()),
        ("yaw", pa.float64()),
        ("bearing_deg", pa.float64()),
        ("goal_bearing_deg", pa.float64()),
        ("sector", pa.string()),
        ("decision", pa.string()),
        ("label", pa.string()),
        ("source", pa.string()),
        ("world_id", pa.string()),
        ("seed", pa.int64()),
        ("episode", pa.int64()),
        ("step", pa.int64()),
        ("format", pa.string()),
    ]
)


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
    rows = []
    names = {1: "STRAIGHT", 2: "LEFT", 3: "RIGHT"}
    for d in (1, 2, 3):
        _, hit, _ = sim.step_many(poses, np.full(len(poses), d))
        for i, pose in enumerate(poses):
            bearing = float(yaw_to_bearing_deg(pose[2]))
            rows.append(
                {
                    "ranges": scans[i],
                    "x": pose[0],
                    "y": pose[1],
                    "yaw": pose[2],
                    "bearing_deg": bearing,
                    "goal_bearing_deg": 0.0,
                    "sector": sector_of(bearing).value,
                    "decision": names[d],
                    "label": "bad" if hit[i] else "good",
                    "source": source,
                    "world_id": world.world_id,
                    "seed": seed,
                    "episode": 0,
                    "step": i,
                    "format": "selfnav-records/1",
                }
            )
    columns = {name: [r[name] for r in rows] for name in SCHEMA.names}
    columns["ranges"] = pa.FixedSizeListArray.from_arrays(
        pa.array(np.concatenate([r["ranges"] for r in rows]), pa.float32()), BEAMS
    )
    return pa.table(columns, schema=SCHEMA)


def write_records(directory: Path, table: pa.Table, shards: int = 2) -> Path:
    """Write ``table`` as Parquet shards in ``directory``."""
    directory.mkdir(parents=True, exist_ok=True)
    bounds = np.linspace(0, len(table), shards + 1).astype(int)
    for k in range(shards):
        part = table.slice(bounds[k], bounds[k + 1] - bounds[k])
        pq.write_table(part, directory / f"part-{k:05d}.parquet")
    return directory
