"""Ways the fault-injection suite damages things, each the way it happens in the field."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from selfnav.data import records


def damage(
    path: Path, offset: int | None = None, length: int = 64, offset_fraction: float | None = None
) -> None:
    """XOR ``length`` bytes of ``path`` with 0xFF, from ``offset`` (or a fraction of the
    size): a flipped run of bits on disk."""
    data = bytearray(path.read_bytes())
    start = offset if offset is not None else int(len(data) * (offset_fraction or 0.5))
    for i in range(start, min(start + length, len(data))):
        data[i] ^= 0xFF
    path.write_bytes(bytes(data))


def drop_last_listed(directory: Path) -> None:
    """Make ``directory`` what a collection killed before its last shard leaves: the
    last shard neither written nor listed."""
    manifest = records.read_manifest(directory)
    last = manifest.shards[-1]["name"]
    (directory / last).unlink()
    records.write_manifest(directory, replace(manifest, shards=manifest.shards[:-1]))
