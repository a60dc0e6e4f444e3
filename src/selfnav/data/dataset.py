"""A records directory that verifies itself, and the one reader every command uses.

Why: a directory of Parquet shards can lose a shard (deleted, a collection killed
half-way), gain one (copied in from another job, a folder that happens to be named
like a shard) or have one damaged (a flipped bit, a truncated copy) and still read
back as valid Parquet. Version 2 of ``_manifest.json`` therefore lists every shard
the job wrote, with its record counts and the size and SHA-256 of its bytes, and
:func:`open_dataset` checks before a byte of a shard is used:

* **completeness**: every listed shard is there, and a collection job's shards add
  up to the good records it was asked for;
* **membership**: every ``*.parquet`` in the directory is listed (a file or folder
  that is not refuses the directory);
* **content**: a shard's bytes have the listed size and SHA-256 (the hash covers the
  file, not its columns, so new columns or a schema version change nothing here),
  its row count is the listed one, it carries the job's hash in its stats, and every
  Parquet page's CRC-32 is checked as it is decoded.

A problem raises :class:`DatasetError`, one line naming the shard or the directory.
``allow_partial=True`` (the command line's ``--allow-partial``) uses what verifies
and skips the rest; every skip is a line in :attr:`Dataset.notes`, which commands
print and models keep in their metadata.

Writers use :func:`write_listed_shard` (a worker writes a shard and returns its
entry; the one process that owns the manifest lists it with :func:`list_shard`) or
:func:`append_shard` (``selfnav drive``, ``bag import``: one process appends shards
to an open-ended directory).
"""

from __future__ import annotations

import hashlib
import os
import re
import time
from collections.abc import Iterator, Mapping
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from selfnav import atomic
from selfnav.data import records

#: What every shard name in a manifest looks like (``write_shard``'s rule, plus the suffix).
_SHARD_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]*\.parquet$")
_SHA256 = re.compile(r"^[0-9a-f]{64}$")
#: How to finish or bypass an incomplete directory, appended to messages.
_HOW = "pass --allow-partial to use only what verifies"


class DatasetError(records.RecordError):
    """A records directory that is incomplete, mixed or damaged; the message names the file."""


@dataclass(frozen=True)
class ShardEntry:
    """One shard as the manifest lists it.

    Attributes:
        name: file name inside the directory (``part-000003.parquet``).
        records: rows in the shard.
        good: rows labelled ``good``.
        bytes: size of the file.
        sha256: SHA-256 of the file's bytes, hex.
    """

    name: str
    records: int
    good: int
    bytes: int
    sha256: str

    def to_dict(self) -> dict[str, Any]:
        """The manifest's JSON form."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: Any, where: Path) -> ShardEntry:
        """An entry read from a manifest, checked field by field."""
        if not isinstance(data, dict) or set(data) != {f for f in cls.__dataclass_fields__}:
            raise DatasetError(
                f"{where}: a shard entry is not {{name, records, good, bytes, sha256}}"
            )
        name, sha = data["name"], data["sha256"]
        if not isinstance(name, str) or not _SHARD_NAME.match(name):
            raise DatasetError(f"{where}: bad shard name {name!r} in the shard list")
        if not isinstance(sha, str) or not _SHA256.match(sha):
            raise DatasetError(f"{where}: shard {name}: sha256 is not 64 hex digits")
        for key in ("records", "good", "bytes"):
            value = data[key]
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise DatasetError(f"{where}: shard {name}: {key} is not a whole number >= 0")
        if data["good"] > data["records"]:
            raise DatasetError(f"{where}: shard {name}: more good records than records")
        return cls(name, data["records"], data["good"], data["bytes"], sha)


def digest(content: bytes | memoryview) -> str:
    """SHA-256 of ``content``, hex (the manifest's content hash)."""
    return hashlib.sha256(content).hexdigest()


def _good_count(table: pa.Table) -> int:
    return int(pc.sum(pc.equal(table.column("label"), "good")).as_py() or 0)


def write_listed_shard(
    directory: str | os.PathLike,
    table: pa.Table,
    name: str,
    stats: Mapping[str, Any] | None = None,
    compression: str = "zstd",
) -> ShardEntry:
    """Write shard ``name`` atomically and return the entry the manifest should list.

    The bytes are hashed in memory before they are written, so the hash costs no
    second read. The caller lists the entry (:func:`list_shard`) after this returns:
    a shard killed before it is listed is found unlisted, and ``collect --resume``
    adopts it only if it carries the job's hash.
    """
    content = records.encode_shard(table, name, stats, compression)
    atomic.write_bytes(Path(directory) / f"{name}{records.SHARD_SUFFIX}", content)
    return ShardEntry(
        f"{name}{records.SHARD_SUFFIX}",
        int(table.num_rows),
        _good_count(table),
        len(content),
        digest(content),
    )


def with_shard(manifest: records.Manifest, entry: ShardEntry) -> records.Manifest:
    """``manifest`` listing ``entry`` (replacing an older entry of the same name)."""
    kept = [s for s in manifest.shards if s.get("name") != entry.name]
    shards = sorted([*kept, entry.to_dict()], key=lambda s: str(s.get("name")))
    return replace(manifest, shards=shards)


class ShardLister:
    """The one process that owns a job's manifest lists shards as they land.

    Why not rewrite the manifest after every shard: each rewrite is an atomic write
    with two fsyncs, a few percent of a chunk's time on a busy disk. A shard written
    but not yet listed is safe (it carries the job's hash, so ``collect --resume``
    adopts it), so the manifest is rewritten at most every ``every_s`` seconds, and
    always by :meth:`flush` (the collector calls it when it stops, however it stops).
    """

    def __init__(
        self, directory: str | os.PathLike, manifest: records.Manifest, every_s: float = 5.0
    ) -> None:
        self.directory = Path(directory)
        self.manifest = manifest
        self.every_s = every_s
        self._written = time.monotonic()
        self._dirty = False

    def add(self, entry: ShardEntry) -> None:
        """List ``entry``; the manifest is rewritten if the last rewrite is old enough."""
        self.manifest = with_shard(self.manifest, entry)
        self._dirty = True
        if time.monotonic() - self._written >= self.every_s:
            self.flush()

    def flush(self) -> None:
        """Rewrite the manifest now if anything was listed since the last rewrite."""
        if self._dirty:
            records.write_manifest(self.directory, self.manifest)
            self._written, self._dirty = time.monotonic(), False


def list_shard(directory: str | os.PathLike, entry: ShardEntry) -> records.Manifest:
    """Add ``entry`` to the directory's manifest (rewritten atomically); returns it."""
    manifest = records.read_manifest(directory)
    if manifest is None:
        raise DatasetError(f"{directory}: no {records.MANIFEST_NAME} to list {entry.name} in")
    manifest = with_shard(manifest, entry)
    records.write_manifest(directory, manifest)
    return manifest


def append_shard(
    directory: str | os.PathLike,
    table: pa.Table,
    name: str,
    stats: Mapping[str, Any] | None = None,
) -> Path:
    """Add one shard to an open-ended directory (no target: ``selfnav drive``, ``bag
    import``), creating its manifest the first time; returns the shard's path.

    Refuses a directory that holds a collection job, or unlisted shards.
    """
    directory = Path(directory)
    manifest = records.read_manifest(directory) if directory.is_dir() else None
    if manifest is None:
        if directory.is_dir() and shard_files(directory):
            raise DatasetError(
                f"{directory}: holds shards but no {records.MANIFEST_NAME}; choose another folder"
            )
        sources = table.column("source").unique().to_pylist() if table.num_rows else []
        worlds = table.column("world_id").unique().to_pylist() if table.num_rows else []
        manifest = records.Manifest(
            world_id=str(worlds[0]) if len(worlds) == 1 else "",
            mode=str(sources[0]) if len(sources) == 1 else "mixed",
            seed=0,
            good=0,
            chunk_good=0,
        )
        directory.mkdir(parents=True, exist_ok=True)
    elif manifest.good:
        raise DatasetError(
            f"{directory}: holds a {manifest.mode} collection job; add records in another folder"
        )
    entry = write_listed_shard(directory, table, name, stats)
    records.write_manifest(directory, with_shard(manifest, entry))
    return directory / entry.name


def shard_files(directory: Path) -> list[Path]:
    """Every entry named like a shard (``*.parquet``, not hidden), files or not, by name."""
    return sorted(
        p
        for p in directory.iterdir()
        if p.name.endswith(records.SHARD_SUFFIX) and p.name[0] not in "._"
    )


def entries_of(manifest: records.Manifest, where: Path) -> list[ShardEntry]:
    """The manifest's shard list, checked (no duplicates), in name order: the order
    records are read in."""
    entries = sorted(
        (ShardEntry.from_dict(s, where) for s in manifest.shards), key=lambda e: e.name
    )
    names = [e.name for e in entries]
    if len(set(names)) != len(names):
        raise DatasetError(f"{where}: a shard is listed twice")
    return entries


def read_verified(path: Path, entry: ShardEntry) -> bytes:
    """The bytes of ``path`` if they are the ones ``entry`` lists; else a one-line error."""
    if path.is_dir() or not path.exists():
        raise DatasetError(f"{path}: missing (listed in {records.MANIFEST_NAME})")
    try:
        content = path.read_bytes()
    except OSError as exc:
        raise DatasetError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    if len(content) != entry.bytes:
        raise DatasetError(
            f"{path}: {len(content)} bytes, {records.MANIFEST_NAME} lists {entry.bytes} "
            "(truncated or replaced)"
        )
    if digest(content) != entry.sha256:
        raise DatasetError(
            f"{path}: content differs from its SHA-256 in {records.MANIFEST_NAME} (damaged)"
        )
    return content


@dataclass
class Dataset:
    """A verified records directory: the shards to read, and what was let through.

    Attributes:
        directory: the records directory.
        manifest: its manifest (``None`` only with ``allow_partial`` and no manifest).
        entries: the shards that will be read, in manifest order.
        notes: one line for each thing ``allow_partial`` let through (empty: complete
            and verified).
    """

    directory: Path
    manifest: records.Manifest | None
    entries: list[ShardEntry]
    notes: list[str] = field(default_factory=list)
    _checked: dict[str, tuple[int, int]] = field(default_factory=dict, repr=False)

    @property
    def partial(self) -> bool:
        """Whether anything is missing, unverified or skipped."""
        return bool(self.notes)

    @property
    def paths(self) -> list[Path]:
        """The shards' paths."""
        return [self.directory / e.name for e in self.entries]

    @property
    def records(self) -> int:
        """Rows in the shards to read."""
        return sum(e.records for e in self.entries)

    def _content(self, entry: ShardEntry) -> bytes:
        path = self.directory / entry.name
        if not entry.sha256:  # unverified (allow_partial, no shard list)
            return path.read_bytes()
        stamp = _stamp(path)
        if self._checked.get(entry.name) == stamp:
            return path.read_bytes()
        content = read_verified(path, entry)
        self._checked[entry.name] = stamp
        return content

    def read_shard(
        self, entry: ShardEntry, columns: list[str] | None = None
    ) -> tuple[pa.Table, dict[str, Any]]:
        """One shard's table and stats, its bytes verified before they are decoded."""
        path = self.directory / entry.name
        content = self._content(entry)
        table = records.read_shard(path, columns, content=content)
        stats = records.shard_stats(path, content)
        if entry.sha256 and table.num_rows != entry.records:
            raise DatasetError(
                f"{path}: {table.num_rows} records, {records.MANIFEST_NAME} lists {entry.records}"
            )
        job = stats.get("job")
        manifest = self.manifest
        if manifest is not None and manifest.good and job not in (None, manifest.job_hash):
            raise DatasetError(f"{path}: a shard of another job (its job hash {job!r})")
        return table, stats

    def iter_tables(
        self, columns: list[str] | None = None
    ) -> Iterator[tuple[Path, pa.Table, dict[str, Any]]]:
        """Each shard's path, table and stats in order: one shard in memory at a time."""
        for entry in self.entries:
            table, stats = self.read_shard(entry, columns)
            yield self.directory / entry.name, table, stats

    def read(self, columns: list[str] | None = None) -> pa.Table:
        """Every record of the shards to read, in order."""
        tables = [table for _, table, _ in self.iter_tables(columns)]
        if not tables:
            schema = records.SCHEMA
            if columns is not None:
                schema = pa.schema([schema.field(c) for c in columns])
            return schema.empty_table()
        return pa.concat_tables(tables)

    def take(self, positions: np.ndarray, columns: list[str]) -> pa.Table:
        """Rows at ``positions`` (indices into :meth:`read`'s order), read shard by shard."""
        positions = np.asarray(positions, dtype=np.int64)
        order = np.argsort(positions, kind="stable")
        sizes = np.array([e.records for e in self.entries], dtype=np.int64)
        bounds = np.concatenate(([0], np.cumsum(sizes)))
        wanted = positions[order]
        shard_of = np.searchsorted(bounds, wanted, side="right") - 1
        parts = []
        for k in np.unique(shard_of):
            local = wanted[shard_of == k] - bounds[k]
            table, _ = self.read_shard(self.entries[int(k)], columns)
            parts.append(table.take(pa.array(local, type=pa.int64())))
        if not parts:
            return pa.schema([records.SCHEMA.field(c) for c in columns]).empty_table()
        taken = pa.concat_tables(parts)
        inverse = np.empty_like(order)
        inverse[order] = np.arange(len(order))
        return taken.take(pa.array(inverse, type=pa.int64()))

    def verify(self) -> None:
        """Read every shard once (all checks); raises on the first problem."""
        for entry in self.entries:
            self.read_shard(entry, ["label"])


def _stamp(path: Path) -> tuple[int, int]:
    st = path.stat()
    return st.st_size, st.st_mtime_ns


def open_dataset(directory: str | os.PathLike, allow_partial: bool = False) -> Dataset:
    """The verified reader of a records directory (see the module docstring).

    Raises:
        DatasetError: naming the directory or the first shard at fault, unless
            ``allow_partial``; then the problem is a line in :attr:`Dataset.notes`.
    """
    directory = Path(directory)
    if not directory.exists():
        raise DatasetError(f"{directory}: no such records directory")
    if not directory.is_dir():
        raise DatasetError(f"{directory}: is a file, not a records directory")
    manifest = records.read_manifest(directory)
    on_disk = shard_files(directory)
    notes: list[str] = []

    def problem(text: str) -> None:
        if not allow_partial:
            raise DatasetError(text)
        notes.append(text)

    if manifest is None or manifest.version < 2:
        if not on_disk:
            raise DatasetError(f"{directory}: no record shards")
        why = (
            f"no {records.MANIFEST_NAME}"
            if manifest is None
            else f"its {records.MANIFEST_NAME} (version 1) lists no shard hashes"
        )
        problem(
            f"{directory}: {why}, so its shards cannot be verified (`selfnav collect --resume` "
            "with the job's options adds the hashes; --allow-partial reads them unverified)"
        )
        files = [p for p in on_disk if p.is_file()]
        return Dataset(directory, manifest, [ShardEntry(p.name, 0, 0, 0, "") for p in files], notes)
    where = directory / records.MANIFEST_NAME
    entries = entries_of(manifest, where)
    listed = {e.name for e in entries}
    for path in on_disk:
        if path.name not in listed:
            problem(_unlisted(path, manifest))
    kept = []
    for entry in entries:
        path = directory / entry.name
        if not path.is_file():
            problem(f"{path}: missing (listed in {records.MANIFEST_NAME}); {_HOW}")
        else:
            kept.append(entry)
    if manifest.good:
        good = sum(e.good for e in entries)
        chunks = chunk_count(manifest)
        if good < manifest.good:
            problem(
                f"{directory}: incomplete collection: {len(entries)} of {chunks} shards, "
                f"{good:,} of {manifest.good:,} good records (`selfnav collect --resume` "
                f"finishes it; {_HOW})"
            )
    dataset = Dataset(directory, manifest, kept, notes)
    if allow_partial:
        dataset.entries = [e for e in kept if _usable(dataset, e)]
    if not dataset.entries:
        raise DatasetError(f"{directory}: no record shards" + (" that verify" if kept else ""))
    return dataset


def _unlisted(path: Path, manifest: records.Manifest) -> str:
    """What to say about a ``*.parquet`` the manifest does not list."""
    if path.is_file():
        try:
            own = records.shard_stats(path).get("job") == manifest.job_hash
        except records.RecordError:
            own = False
        if own:
            return (
                f"{path}: written by this job but not yet listed in {records.MANIFEST_NAME} "
                "(the collection stopped early); `selfnav collect --resume` lists it"
            )
    kind = "a folder" if path.is_dir() else "a file"
    return (
        f"{path}: {kind} not listed in {records.MANIFEST_NAME} (from another job, or copied "
        "in); move it out"
    )


def _usable(dataset: Dataset, entry: ShardEntry) -> bool:
    """Whether a shard verifies; if not, a note says why (``allow_partial`` only)."""
    try:
        dataset.read_shard(entry, ["label"])
    except records.RecordError as exc:
        dataset.notes.append(str(exc))
        return False
    return True


def chunk_count(manifest: records.Manifest) -> int:
    """Chunks (so shards) of a collection job's manifest, counted without listing them."""
    if manifest.chunk_good <= 0:
        return 1 if manifest.good else 0
    return -(-manifest.good // manifest.chunk_good)
