"""Where a job's chunks run: local worker processes, or tasks on a Ray cluster."""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import FIRST_EXCEPTION, Future, wait
from pathlib import Path
from typing import Any

import pyarrow as pa

from selfnav.collection.chunks import collect_chunk, write_chunk, write_table
from selfnav.collection.config import CollectConfig
from selfnav.data.dataset import ShardEntry
from selfnav.executors import RayExecutor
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
        _drain(pending, lambda result: finished(*result))


def _drain(pending: set[Future], done: Callable[[Any], None]) -> None:
    """Hand each future's result to ``done`` as it lands; on an error cancel the rest."""
    try:
        while pending:
            complete, pending = wait(pending, return_when=FIRST_EXCEPTION)
            for future in complete:
                done(future.result())
    except BaseException:
        for future in pending:
            future.cancel()
        raise


def _chunk_from_json(
    world_json: str, config: CollectConfig, index: int, robot: RobotConfig | None
) -> tuple[int, pa.Table, dict[str, Any]]:  # pragma: no cover - runs in Ray workers
    # Rebuilt from JSON: arrays Ray hands over are read-only, which compiled kernels
    # would have to be compiled again for.
    return (index, *collect_chunk(World.from_json(world_json), config, index, robot))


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
    with RayExecutor(workers, address) as pool:
        world_ref = pool.put(world.to_json())
        pending = {pool.submit(_chunk_from_json, world_ref, config, i, robot) for i in todo}

        # The driver writes the shards, so workers on other machines need no shared disk.
        def write(result: tuple[int, pa.Table, dict[str, Any]]) -> None:
            index, table, stats = result
            finished(stats, write_table(out, index, table, stats, config.compression))

        _drain(pending, write)
