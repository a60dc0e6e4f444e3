"""One chunk of a collection job: walk, scan the kept poses, and write the shard.

A chunk is the unit of work handed to a worker (a local process or a Ray task);
everything it draws comes from :func:`~selfnav.collection.config.chunk_rng`, so its
records never depend on which worker ran it.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from selfnav import vocabulary
from selfnav.collection.config import (
    EPISODE_STRIDE,
    CollectConfig,
    chunk_rng,
    realism_rng,
    shard_name,
)
from selfnav.collection.directory import job_manifest
from selfnav.collection.expert_data import ExpertWalker
from selfnav.collection.unsupervised import PaperRules, RawRecords, UnsupervisedWalker
from selfnav.controllers.expert import ExpertConfig
from selfnav.data import records
from selfnav.data.dataset import ShardEntry, write_listed_shard
from selfnav.sim.compiled import Arena
from selfnav.sim.kinematics import RobotConfig
from selfnav.sim.lidar import Lidar
from selfnav.sim.real_lidar import real_readings
from selfnav.sim.realism import Realism
from selfnav.sim.world import World


class CollectionError(ValueError, RuntimeError):
    """A chunk that cannot be collected as asked (the world or the options leave no room).

    A ``ValueError`` (the command line prints it as one line), and still the
    ``RuntimeError`` it was before."""


def records_table(
    raw: RawRecords,
    world: World,
    config: CollectConfig,
    chunk: int,
    lidar: Lidar | None = None,
    noise_rng: np.random.Generator | None = None,
    period_s: float | None = None,
) -> pa.Table:
    """Scan each record's pose and build its records table.

    Exactly, without realism; with ``config.realism`` the scans (skewed along each
    record's arrival command, a move lasting ``period_s``) and the compass
    readings get the profile's errors, drawn from ``noise_rng``.
    """
    if len(raw) and raw.episodes.max() >= EPISODE_STRIDE:
        raise CollectionError(f"chunk {chunk}: more than {EPISODE_STRIDE} runs; use smaller chunks")
    period = period_s or RobotConfig().decision_period_s
    realism = Realism.profile(config.realism)
    ranges, bearings = real_readings(
        world, raw.poses, realism, noise_rng, period, raw.arrivals, lidar
    )
    return records.decision_table(
        ranges,
        raw.poses,
        bearings,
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
    realism = Realism.profile(config.realism)
    noise_rng = realism_rng(config.seed, index) if realism.active else None
    walker: UnsupervisedWalker | ExpertWalker
    if config.mode == "unsupervised":
        arena = Arena.build(world, robot, config.goal_bearing_deg)
        rules = PaperRules(config.horizon, config.reset_at_goal)
        walker = UnsupervisedWalker(arena, rng, rules, motion=realism.motion, noise_rng=noise_rng)
    else:
        walker = ExpertWalker(
            world,
            rng,
            robot,
            config.goal_bearing_deg,
            ExpertConfig(config.depth),
            config.north_reset,
            motion=realism.motion,
            noise_rng=noise_rng,
        )
    raw = walker.run(target, max_decisions=target * config.max_decisions_per_good)
    if walker.good < target:
        raise CollectionError(
            f"chunk {index}: only {walker.good} good decisions in {walker.counts['decisions']} "
            "decisions; the world leaves the robot no room to move"
            + (f" for --horizon {config.horizon}" if config.mode == "unsupervised" else "")
        )
    period = (robot or RobotConfig()).decision_period_s
    table = records_table(raw, world, config, index, noise_rng=noise_rng, period_s=period)
    stats: dict[str, Any] = {
        "chunk": index,
        "job": job_manifest(world, config, robot).job_hash,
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
) -> tuple[dict[str, Any], ShardEntry]:
    """Run chunk ``index`` and write its shard; returns its stats and manifest entry."""
    table, stats = collect_chunk(world, config, index, robot)
    return stats, write_table(out, index, table, stats, config.compression)


def write_table(
    out: Path, index: int, table: pa.Table, stats: dict, compression: str
) -> ShardEntry:
    """Write chunk ``index``'s shard (its entry for the manifest is returned); a failure
    names the shard and says how to go on."""
    try:
        return write_listed_shard(out, table, shard_name(index), stats, compression)
    except OSError as exc:
        raise OSError(
            f"cannot write shard {shard_name(index)} in {out} ({exc.strerror or exc}); "
            "the shards already written are intact, and --resume carries on from them"
        ) from None
