"""Where a job's chunks run: local worker processes, or tasks on a Ray cluster."""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import FIRST_EXCEPTION, wait
from pathlib import Path
from typing import Any

import pyarrow as pa

from selfnav.collection.chunks import collect_chunk, write_chunk, write_table
from selfnav.collection.config import CollectConfig
from selfnav.data.dataset import ShardEntry
from selfnav.pools import process_pool
from selfnav.sim.kinematics import RobotConfig
from selfnav.sim.world import World

#: Called with each finished chunk's stats and its shard's manifest entry.
Finished = Callable[[dict[str, Any], ShardEntry], None]


def run_local(
    out: Path,
    world: World,
    config: CollectConfig,
    robot: RobotConfig | None,
    todo: list[int],
    workers: int,
    finished: Finished,
) -> None:
    """Run chunks ``todo`` on ``workers`` local processes; each writes its own shard."""
    with process_pool(workers, preload=["selfnav.collection.chunks"]) as pool:
        pending = {pool.submit(write_chunk, out, world, config, i, robot) for i in todo}
        try:
            while pending:
                complete, pending = wait(pending, return_when=FIRST_EXCEPTION)
                for future in complete:
                    finished(*future.result())
        except BaseException:
            for future in pending:
                future.cancel()
            raise


def import_ray() -> Any:
    """Ray, or a clear error saying how to install it."""
    try:
        import ray
    except ImportError:
        raise ValueError(
            "--backend ray needs Ray: pip install 'selfnav[ray]' (or pip install ray)"
        ) from None
    return ray


def _chunk_from_json(
    world_json: str, config: CollectConfig, index: int, robot: RobotConfig | None
) -> tuple[pa.Table, dict[str, Any]]:  # pragma: no cover - runs in Ray workers
    # Rebuilt from JSON: arrays Ray hands over are read-only, which compiled kernels
    # would have to be compiled again for.
    return collect_chunk(World.from_json(world_json), config, index, robot)


def run_ray(
    out: Path,
    world: World,
    config: CollectConfig,
    robot: RobotConfig | None,
    todo: list[int],
    workers: int,
    address: str | None,
    finished: Finished,
) -> None:
    """Run chunks ``todo`` as Ray tasks, at most ``workers`` at a time."""
    ray = import_ray()
    started_here = not ray.is_initialized()
    if started_here:
        ray.init(address=address, include_dashboard=False, log_to_driver=False)
    try:
        remote = ray.remote(_chunk_from_json)
        world_ref = ray.put(world.to_json())
        pending: dict[Any, int] = {}
        queue = list(todo)
        # The driver writes the shards, so workers on other machines need no shared disk.
        while queue or pending:
            while queue and len(pending) < workers:
                index = queue.pop(0)
                pending[remote.remote(world_ref, config, index, robot)] = index
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                index = pending.pop(ref)
                table, stats = ray.get(ref)
                finished(stats, write_table(out, index, table, stats, config.compression))
    finally:
        if started_here:
            ray.shutdown()
