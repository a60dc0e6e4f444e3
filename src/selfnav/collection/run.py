"""A collection job: seeded chunks, one shard each, run on local processes or on Ray.

The job's records depend only on its seed, world, mode and options, never on
how many workers ran it or in which order they finished:

* the target of ``N`` good records is split into chunks of ``chunk_good``
  (the last one smaller); chunk ``i`` draws everything from
  ``SeedSequence(seed).spawn(...)[i]`` (``SeedSequence(seed, spawn_key=(i,))``)
  and stops at its own target, so its records are the first of its walk;
* chunk ``i`` is written as shard ``part-<i>.parquet``, atomically; the
  directory's records in shard order are the first ``N`` good by (chunk, order);
* ``resume`` skips the chunks whose shards are already whole, so a run killed at
  any point (even ``kill -9``) ends, once resumed, with exactly the records an
  uninterrupted run writes.

Local workers are separate processes (a fork server), so a script that calls
:func:`collect` with ``workers > 1`` needs the usual ``if __name__ == "__main__":``
guard. A shard's ``episode`` is ``chunk * EPISODE_STRIDE + run`` and ``step`` the
decision point within that run, so every record is traceable to its walk.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from selfnav.collection.backends import run_local, run_ray
from selfnav.collection.chunks import write_chunk
from selfnav.collection.config import BACKENDS, CollectConfig
from selfnav.collection.directory import job_manifest, prepare_directory
from selfnav.collection.progress import CollectProgress
from selfnav.collection.summary import CollectSummary
from selfnav.data import records
from selfnav.data.dataset import ShardEntry, ShardLister, shard_files
from selfnav.executors import import_ray
from selfnav.resources import check_disk, check_memory
from selfnav.sim.kinematics import RobotConfig
from selfnav.sim.usability import check_usable
from selfnav.sim.world import World

#: Disk a good record takes in a shard, at most (~960 bytes measured, unsupervised and
#: expert alike, zstd level 1), and memory while its chunk is built (scans as float32
#: and float64, the walk's buffers, the encoded shard).
DISK_BYTES_PER_GOOD = 1_200
MEMORY_BYTES_PER_GOOD = 12_000


def forget_empty_job(out: Path, created: bool) -> None:
    """After a failed start, remove the manifest of a job that wrote no shard (so the
    corrected rerun is not blocked), and ``out`` itself if this run ``created`` it and
    that leaves it empty."""
    try:
        manifest = records.read_manifest(out)
    except records.RecordError:
        return
    if manifest is None or manifest.shards or shard_files(out):
        return
    (out / records.MANIFEST_NAME).unlink(missing_ok=True)
    if created:
        with contextlib.suppress(OSError):
            out.rmdir()


def collect(
    world: World,
    config: CollectConfig,
    out: str | os.PathLike,
    workers: int = 1,
    resume: bool = False,
    backend: str = "local",
    robot: RobotConfig | None = None,
    progress: bool = False,
    address: str | None = None,
    on_chunk: Callable[[dict[str, Any]], None] | None = None,
) -> CollectSummary:
    """Run a collection job into ``out``.

    Args:
        world: the world to collect in.
        config: the job.
        out: records directory; must be new or empty unless ``resume``.
        workers: processes (local) or concurrent tasks (Ray).
        resume: finish the job already in ``out`` (same world, format, mode, seed,
            size and options), skipping the shards it has.
        backend: ``local`` worker processes, or ``ray``.
        robot: the robot (the paper's by default).
        progress: show a progress bar.
        address: Ray cluster address (``None``: a local Ray).
        on_chunk: called with each new chunk's stats as it is written.
    """
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}: expected one of {', '.join(BACKENDS)}")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers <= 0:
        raise ValueError(f"workers must be a whole number > 0, got {workers!r}")
    if backend == "ray":
        import_ray()  # before anything is written

    out = Path(out)
    started = time.perf_counter()
    check_usable(world, robot)
    if not resume:
        check_resources(out, config, config.good, workers)
    manifest = job_manifest(world, config, robot)
    created = not out.exists()
    done = prepare_directory(out, manifest, config, resume)
    try:
        if resume:
            left = config.good - sum(int(stats["good"]) for stats in done.values())
            check_resources(out, config, max(left, 0), workers)
        summary = _run_chunks(
            out,
            world,
            config,
            manifest,
            done,
            workers,
            backend,
            robot,
            address,
            progress,
            on_chunk,
            started,
        )
    except BaseException:
        forget_empty_job(out, created)
        raise
    summary.seconds = time.perf_counter() - started
    return summary


def check_resources(out: Path, config: CollectConfig, good: int, workers: int) -> None:
    """Refuse a job whose shards cannot fit on the disk, or whose chunks cannot fit in
    memory, before anything is written (the estimates are measured upper bounds)."""
    check_disk(out, good * DISK_BYTES_PER_GOOD, f"--good {good:,}")
    at_once = max(1, min(workers, -(-good // config.chunk_good)))
    check_memory(
        at_once * min(good, config.chunk_good) * MEMORY_BYTES_PER_GOOD,
        f"--chunk-good {config.chunk_good:,} on {at_once} worker(s)",
    )


def _run_chunks(
    out: Path,
    world: World,
    config: CollectConfig,
    manifest: records.Manifest,
    done: dict[int, dict[str, Any]],
    workers: int,
    backend: str,
    robot: RobotConfig | None,
    address: str | None,
    progress: bool,
    on_chunk: Callable[[dict[str, Any]], None] | None,
    started: float,
) -> CollectSummary:
    """Run the chunks not ``done``, listing each shard in the manifest as it lands."""
    targets = config.chunk_targets()
    summary = CollectSummary(out, len(targets), resumed=len(done))
    for stats in done.values():
        summary.add(stats, new=False)
    todo = [i for i in range(len(targets)) if i not in done]
    bar = CollectProgress(config, summary, started) if progress else None

    lister = ShardLister(out, records.read_manifest(out) or manifest)

    def finished(stats: dict[str, Any], entry: ShardEntry) -> None:
        lister.add(entry)  # only this process writes the manifest
        summary.add(stats, new=True)
        if bar is not None:
            bar.update(stats)
        if on_chunk is not None:
            on_chunk(stats)

    try:
        if backend == "ray":
            run_ray(out, world, config, robot, todo, workers, address, finished)
        elif workers == 1 or len(todo) <= 1:
            for index in todo:
                finished(*write_chunk(out, world, config, index, robot))
        else:
            run_local(out, world, config, robot, todo, workers, finished)
    finally:
        lister.flush()
        if bar is not None:
            bar.close()
    return summary
