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
from selfnav.data import dataset, records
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
    """Check ``out`` against the job; the chunks already written (verified) and their stats.

    A directory whose manifest lists no shard and that holds none (a job that failed or
    was killed before its first shard) is started afresh. On ``resume``, listed shards
    are verified against their hashes, a listed shard that is gone is collected again,
    and an unlisted shard is adopted only if it is one this job would have written
    (a shard killed between being written and being listed, or a version-1 directory).
    """
    if out.exists() and not out.is_dir():
        raise ValueError(f"{out}: exists and is not a directory")
    existing = records.read_manifest(out) if out.exists() else None
    on_disk = dataset.shard_files(out) if out.exists() else []
    if existing is None or (not existing.shards and not on_disk and not resume):
        if on_disk:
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
    where = out / records.MANIFEST_NAME
    listed = (
        {e.name: e for e in dataset.entries_of(existing, where)} if existing.version >= 2 else {}
    )
    targets = config.chunk_targets()
    done: dict[int, dict[str, Any]] = {}
    current = manifest
    for name, entry in listed.items():
        path = out / name
        if not path.exists():
            continue  # gone: collected again
        content = dataset.read_verified(path, entry)
        index, stats = _own_chunk(path, content, targets, manifest)
        done[index] = stats
        current = dataset.with_shard(current, entry)
    for path in on_disk:
        if path.name in listed:
            continue
        if not path.is_file():
            raise ValueError(f"{path}: a folder, not a shard of this job; move it out")
        content = path.read_bytes()
        index, stats = _own_chunk(path, content, targets, manifest, existing.version >= 2)
        table = records.read_shard(path, content=content)  # whole: every page checked
        entry = dataset.ShardEntry(
            path.name,
            table.num_rows,
            int(stats["good"]),
            len(content),
            dataset.digest(content),
        )
        done[index] = stats
        current = dataset.with_shard(current, entry)
    records.write_manifest(out, current)
    return done


def _own_chunk(
    path: Path,
    content: bytes,
    targets: list[int],
    manifest: records.Manifest,
    require_job: bool = False,
) -> tuple[int, dict[str, Any]]:
    """The chunk index and stats of a shard of this job; a clear refusal otherwise."""
    stem = path.name[: -len(records.SHARD_SUFFIX)]
    try:
        index = int(stem.removeprefix("part-"))
    except ValueError:
        raise ValueError(f"{path}: not a shard of this job; move it out") from None
    stats = records.shard_stats(path, content)
    if stem != shard_name(index) or index >= len(targets):
        raise ValueError(f"{path}: not a shard of this job (no chunk {stem}); move it out")
    job = stats.get("job")
    if (job is not None or require_job) and job != manifest.job_hash:
        # Name what the shard is, from its own rows.
        table = records.read_shard(path, ["source", "seed", "world_id"], content=content)
        first = table.slice(0, 1).to_pylist()
        what = (
            "source {source}, seed {seed}, world {world_id}".format(**first[0])
            if first
            else "empty"
        )
        raise ValueError(f"{path}: a shard of another job ({what}); move it out")
    if stats.get("chunk") != index or stats.get("good") != targets[index]:
        raise ValueError(f"{path}: not a shard of this job (chunk or size differ); move it out")
    return index, stats
