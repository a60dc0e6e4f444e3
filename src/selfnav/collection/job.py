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

import math
import os
import time
from collections.abc import Callable
from concurrent.futures import FIRST_EXCEPTION, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from selfnav import atomic, vocabulary
from selfnav.collection.expert_data import ExpertWalker
from selfnav.collection.unsupervised import PaperRules, RawRecords, UnsupervisedWalker
from selfnav.controllers.expert import ExpertConfig
from selfnav.data import records
from selfnav.frames import yaw_to_bearing_deg
from selfnav.pools import process_pool
from selfnav.sim.compiled import Arena
from selfnav.sim.kinematics import RobotConfig
from selfnav.sim.lidar import Lidar
from selfnav.sim.world import World

MODES = ("unsupervised", "expert")
BACKENDS = ("local", "ray")
#: Good records per chunk (and per shard) unless asked otherwise.
DEFAULT_CHUNK_GOOD = 10_000
#: ``episode = chunk * EPISODE_STRIDE + run within the chunk``.
EPISODE_STRIDE = 1_000_000
#: Rows scanned per compiled call when a chunk's table is built (bounds memory).
_SCAN_BLOCK = 4096


@dataclass(frozen=True)
class CollectConfig:
    """One collection job.

    Attributes:
        mode: ``unsupervised`` (the paper's random walk) or ``expert`` (supervised protocol).
        good: good records wanted in all.
        seed: the job's seed (>= 0); chunk ``i`` uses its ``i``-th spawned child.
        chunk_good: good records per chunk, and so per shard.
        horizon: unsupervised: confirmation horizon ``H`` (the paper's 5).
        reset_at_goal: unsupervised: reset at the goal end, discarding unconfirmed decisions.
        depth: expert: moves looked ahead.
        north_reset: expert: reset after this many consecutive decisions in sector N.
        goal_bearing_deg: the goal, degrees clockwise from north.
        max_decisions_per_good: a chunk gives up (a world with no room to move)
            after this many decisions per good record it was asked for.
        compression: Parquet codec of the shards.
    """

    mode: str = "unsupervised"
    good: int = 10_000
    seed: int = 0
    chunk_good: int = DEFAULT_CHUNK_GOOD
    horizon: int = 5
    reset_at_goal: bool = True
    depth: int = 4
    north_reset: int = 5
    goal_bearing_deg: float = 0.0
    max_decisions_per_good: int = 1000
    compression: str = "zstd"

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"unknown mode {self.mode!r}: expected one of {', '.join(MODES)}")
        for name in ("good", "chunk_good", "max_decisions_per_good"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value <= 0:
                raise ValueError(f"{name} must be a whole number > 0, got {value!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)):
            raise ValueError(f"seed must be a whole number, got {self.seed!r}")
        if self.seed < 0:
            raise ValueError(f"seed must be >= 0, got {self.seed}")
        if not math.isfinite(self.goal_bearing_deg):
            raise ValueError(f"goal_bearing_deg must be finite, got {self.goal_bearing_deg!r}")
        PaperRules(self.horizon, self.reset_at_goal)
        ExpertConfig(self.depth)
        if self.north_reset < 0:
            raise ValueError(f"north_reset must be >= 0, got {self.north_reset}")

    @property
    def source(self) -> str:
        """The records' ``source`` column."""
        return "unsupervised" if self.mode == "unsupervised" else "expert"

    def chunk_targets(self) -> list[int]:
        """Good records each chunk collects: ``chunk_good`` each, the last one the rest."""
        full, rest = divmod(self.good, self.chunk_good)
        return [self.chunk_good] * full + ([rest] if rest else [])

    def options(self) -> dict[str, Any]:
        """Everything besides world, mode, seed and sizes that changes the records."""
        common = {"goal_bearing_deg": float(self.goal_bearing_deg)}
        if self.mode == "unsupervised":
            return {**common, "horizon": int(self.horizon), "reset_at_goal": self.reset_at_goal}
        return {**common, "depth": int(self.depth), "north_reset": int(self.north_reset)}


def chunk_rng(seed: int, index: int) -> np.random.Generator:
    """The generator of chunk ``index``: the ``index``-th child of ``SeedSequence(seed)``."""
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(index,))))


def shard_name(index: int) -> str:
    """Name of chunk ``index``'s shard (without suffix)."""
    return f"part-{index:06d}"


def records_table(
    raw: RawRecords,
    world: World,
    config: CollectConfig,
    chunk: int,
    lidar: Lidar | None = None,
) -> pa.Table:
    """Scan each record's pose (exactly, no noise) and build its records table."""
    lidar = lidar or Lidar(world.obstacles)
    n = len(raw)
    ranges = np.empty((n, lidar.config.beams), dtype=np.float32)
    for start in range(0, n, _SCAN_BLOCK):
        block = raw.poses[start : start + _SCAN_BLOCK]
        ranges[start : start + len(block)] = lidar.scan_many(block)
    if n and raw.episodes.max() >= EPISODE_STRIDE:
        raise RuntimeError(f"chunk {chunk}: more than {EPISODE_STRIDE} runs; use smaller chunks")
    return records.decision_table(
        ranges,
        raw.poses,
        yaw_to_bearing_deg(raw.poses[:, 2]) if n else np.empty(0),
        raw.decisions,
        raw.good,
        goal_bearing_deg=config.goal_bearing_deg,
        source=config.source,
        world_id=world.world_id,
        seed=config.seed,
        episodes=chunk * EPISODE_STRIDE + raw.episodes,
        steps=raw.steps,
    )


def folder_counts(table: pa.Table) -> dict[str, int]:
    """Good records per ``<sector>_<decision>`` folder, all twelve listed."""
    good = table.filter(pc.equal(table.column("label"), "good"))
    names, counts = np.unique(records.folder_names(good).astype(str), return_counts=True)
    found = dict(zip(names.tolist(), counts.tolist(), strict=True))
    return {f: int(found.get(f, 0)) for f in vocabulary.FOLDERS}


def collect_chunk(
    world: World, config: CollectConfig, index: int, robot: RobotConfig | None = None
) -> tuple[pa.Table, dict[str, Any]]:
    """Run chunk ``index`` of a job: its records and the facts of how they were made."""
    targets = config.chunk_targets()
    if not 0 <= index < len(targets):
        raise ValueError(f"chunk {index} is outside the job's {len(targets)} chunks")
    target = targets[index]
    started = time.perf_counter()
    rng = chunk_rng(config.seed, index)
    walker: UnsupervisedWalker | ExpertWalker
    if config.mode == "unsupervised":
        arena = Arena.build(world, robot, config.goal_bearing_deg)
        walker = UnsupervisedWalker(arena, rng, PaperRules(config.horizon, config.reset_at_goal))
    else:
        walker = ExpertWalker(
            world,
            rng,
            robot,
            config.goal_bearing_deg,
            ExpertConfig(config.depth),
            config.north_reset,
        )
    raw = walker.run(target, max_decisions=target * config.max_decisions_per_good)
    if walker.good < target:
        raise RuntimeError(
            f"chunk {index}: only {walker.good} good decisions in {walker.counts['decisions']} "
            "decisions; the world leaves the robot no room to move"
        )
    table = records_table(raw, world, config, index)
    stats: dict[str, Any] = {
        "chunk": index,
        "mode": config.mode,
        "good": int(walker.good),
        "records": int(table.num_rows),
        **walker.counts,
        "folders": folder_counts(table),
        "seconds": round(time.perf_counter() - started, 3),
    }
    return table, stats


def write_chunk(
    out: Path, world: World, config: CollectConfig, index: int, robot: RobotConfig | None = None
) -> dict[str, Any]:
    """Run chunk ``index`` and write its shard; returns its stats."""
    table, stats = collect_chunk(world, config, index, robot)
    _write(out, index, table, stats, config.compression)
    return stats


def _write(out: Path, index: int, table: pa.Table, stats: dict, compression: str) -> None:
    try:
        records.write_shard(out, table, shard_name(index), stats=stats, compression=compression)
    except OSError as exc:
        raise OSError(
            f"cannot write shard {shard_name(index)} in {out} ({exc.strerror or exc}); "
            "the shards already written are intact, and --resume carries on from them"
        ) from None


@dataclass
class CollectSummary:
    """What a job did.

    Attributes:
        out: the records directory.
        chunks: chunks in the job.
        resumed: chunks found already written (skipped).
        good: good records in the directory.
        records: records (good and bad) in the directory.
        counts: decisions, collisions, dead ends... summed over the chunks.
        folders: good records per folder.
        seconds: wall time of this run.
        new_good: good records collected by this run (not resumed).
        new_decisions: decisions driven by this run.
    """

    out: Path
    chunks: int
    resumed: int = 0
    good: int = 0
    records: int = 0
    counts: dict[str, int] = field(default_factory=dict)
    folders: dict[str, int] = field(default_factory=lambda: dict.fromkeys(vocabulary.FOLDERS, 0))
    seconds: float = 0.0
    new_good: int = 0
    new_decisions: int = 0

    def add(self, stats: dict[str, Any], new: bool) -> None:
        """Count one chunk in."""
        self.good += int(stats["good"])
        self.records += int(stats["records"])
        for key, value in stats.items():
            if key in ("chunk", "good", "records", "seconds", "mode", "folders"):
                continue
            self.counts[key] = self.counts.get(key, 0) + int(value)
        for name, value in stats["folders"].items():
            self.folders[name] = self.folders.get(name, 0) + int(value)
        if new:
            self.new_good += int(stats["good"])
            self.new_decisions += int(stats.get("decisions", 0))


def _manifest(world: World, config: CollectConfig, robot: RobotConfig | None) -> records.Manifest:
    options = config.options()
    if robot is not None and robot != RobotConfig():
        options["robot"] = repr(robot)
    return records.Manifest(
        world_id=world.world_id,
        mode=config.mode,
        seed=int(config.seed),
        good=int(config.good),
        chunk_good=int(config.chunk_good),
        options=options,
    )


def _prepare(
    out: Path, manifest: records.Manifest, config: CollectConfig, resume: bool
) -> dict[int, dict[str, Any]]:
    """Check ``out`` against the job; the chunks already written and their stats."""
    if out.exists() and not out.is_dir():
        raise ValueError(f"{out}: exists and is not a directory")
    existing = records.read_manifest(out) if out.exists() else None
    shards = records.list_shards(out) if out.exists() else []
    if existing is None:
        if shards:
            raise ValueError(f"{out}: holds shards but no {records.MANIFEST_NAME}; not a job")
        records.write_manifest(out, manifest)
        return {}
    if not resume:
        raise ValueError(
            f"{out} already holds a collection job; pass --resume to finish it, "
            "or choose another --out"
        )
    mismatches = existing.mismatches(manifest)
    if mismatches:
        raise ValueError(
            f"cannot resume {out}: it holds a different job (directory's != this job's: "
            + "; ".join(mismatches)
            + ")"
        )
    atomic.remove_partial_files(out)
    targets = config.chunk_targets()
    done: dict[int, dict[str, Any]] = {}
    for path in shards:
        stem = path.name[: -len(records.SHARD_SUFFIX)]
        try:
            index = int(stem.removeprefix("part-"))
        except ValueError:
            raise ValueError(f"{path}: not a shard of this job") from None
        stats = records.shard_stats(path)
        if (
            stem != shard_name(index)
            or index >= len(targets)
            or stats.get("chunk") != index
            or stats.get("good") != targets[index]
        ):
            raise ValueError(f"{path}: not a shard of this job (chunk or size differ)")
        done[index] = stats
    return done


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
        _import_ray()  # before anything is written
    out = Path(out)
    started = time.perf_counter()
    manifest = _manifest(world, config, robot)
    done = _prepare(out, manifest, config, resume)
    targets = config.chunk_targets()
    summary = CollectSummary(out, len(targets), resumed=len(done))
    for stats in done.values():
        summary.add(stats, new=False)
    todo = [i for i in range(len(targets)) if i not in done]
    bar = _Progress(config, summary, started) if progress else None

    def finished(stats: dict[str, Any]) -> None:
        summary.add(stats, new=True)
        if bar is not None:
            bar.update(stats)
        if on_chunk is not None:
            on_chunk(stats)

    try:
        if backend == "ray":
            _run_ray(out, world, config, robot, todo, workers, address, finished)
        elif workers == 1 or len(todo) <= 1:
            for index in todo:
                finished(write_chunk(out, world, config, index, robot))
        else:
            _run_local(out, world, config, robot, todo, workers, finished)
    finally:
        if bar is not None:
            bar.close()
    summary.seconds = time.perf_counter() - started
    return summary


def _run_local(out, world, config, robot, todo, workers, finished) -> None:
    with process_pool(workers, preload=["selfnav.collection.job"]) as pool:
        pending = {pool.submit(write_chunk, out, world, config, i, robot) for i in todo}
        try:
            while pending:
                complete, pending = wait(pending, return_when=FIRST_EXCEPTION)
                for future in complete:
                    finished(future.result())
        except BaseException:
            for future in pending:
                future.cancel()
            raise


def _import_ray():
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


def _run_ray(out, world, config, robot, todo, workers, address, finished) -> None:
    ray = _import_ray()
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
                _write(out, index, table, stats, config.compression)
                finished(stats)
    finally:
        if started_here:
            ray.shutdown()


class _Progress:
    """A tqdm bar over good records, with rates and the twelve folder counts."""

    def __init__(self, config: CollectConfig, summary: CollectSummary, started: float) -> None:
        from tqdm.auto import tqdm

        self.summary = summary
        self.started = started
        self.bar = tqdm(
            total=config.good,
            initial=summary.good,
            unit="good",
            desc=f"collect {config.mode}",
            mininterval=0.5,
            dynamic_ncols=True,
        )
        self._postfix()

    def _postfix(self) -> None:
        s = self.summary
        dt = max(time.perf_counter() - self.started, 1e-9)
        folders = " ".join(
            f"{sector}:" + "/".join(str(s.folders[f"{sector}_{d}"]) for d in vocabulary.DECISIONS)
            for sector in vocabulary.SECTORS
        )
        self.bar.set_postfix_str(
            f"{s.new_decisions / dt:,.0f} dec/s, {s.new_good / dt:,.0f} good/s | S/L/R {folders}"
        )

    def update(self, stats: dict[str, Any]) -> None:
        self.bar.update(int(stats["good"]))
        self._postfix()

    def close(self) -> None:
        self.bar.close()
