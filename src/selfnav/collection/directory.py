"""A job's records directory: its manifest, and what a resume may reuse.

A directory holds one job. Its ``_manifest.json`` names the job (world, mode,
seed, size, options); a resume checks the job it is asked to run against it and
reuses only the shards that job itself would have written.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from selfnav import atomic
from selfnav.collection.config import CollectConfig, shard_name
from selfnav.data import records
from selfnav.sim.kinematics import RobotConfig
from selfnav.sim.world import World


def job_manifest(
    world: World, config: CollectConfig, robot: RobotConfig | None
) -> records.Manifest:
    """The manifest that identifies this job."""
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


def prepare_directory(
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
