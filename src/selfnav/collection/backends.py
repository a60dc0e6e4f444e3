"""Where a job's chunks run: local worker processes, or tasks on a Ray cluster."""

from __future__ import annotations

import threading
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
#: How long this process waits for the pool's workers before running a chunk itself
#: (forking from a ready server takes milliseconds).
_FIRST_WAIT_S = 0.25


def run_local(
    out: Path,
    world: World,
    config: CollectConfig,
    robot: RobotConfig | None,
    todo: list[int],
    workers: int,
    finished: Finished,
) -> None:
    """Run chunks ``todo`` on ``workers`` local processes; each writes its own shard.

    The first submission blocks until the pool's workers are forked, which waits for
    the fork server's imports (seconds, where it also imports torch for later pools).
    A thread submits the chunks from the front of the list; until it gets through
    its first, this process runs chunks itself from the back: the same shards
    (a chunk's records never depend on who runs it), while a core would be idle.
    """
    left = list(todo)
    lock = threading.Lock()
    up = threading.Event()
    pending: set[Future] = set()
    failed: list[BaseException] = []

    def take(front: bool) -> int | None:
        with lock:
            return (left.pop(0) if front else left.pop()) if left else None

    with process_pool(workers, preload=["selfnav.collection.chunks"]) as pool:

        def feed() -> None:
            try:
                while (index := take(front=True)) is not None:
                    pending.add(pool.submit(write_chunk, out, world, config, index, robot))
                    up.set()
            except BaseException as exc:  # re-raised below, in this process's thread
                failed.append(exc)
            finally:
                up.set()

        feeder = threading.Thread(target=feed, name="selfnav-chunks", daemon=True)
        feeder.start()
        try:
            while not up.wait(_FIRST_WAIT_S) and (index := take(front=False)) is not None:
                finished(*write_chunk(out, world, config, index, robot))
            feeder.join()
            if failed:
                raise failed[0]
        except BaseException:
            with lock:  # stop feeding, and cancel what has not started
                left.clear()
            feeder.join()
            for future in pending:
                future.cancel()
            raise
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
