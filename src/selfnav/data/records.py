"""Decision records on disk: Parquet shards of the ``selfnav-records/2`` format.

A record is one decision taken at one pose: the raw scan there, the pose, the
compass bearing and its sector, the move, whether it was good, where it came
from, and the world and seed that produced it (SPEC section 5). Records are
stored column-wise in Parquet shards under one directory so that millions of
them stay fast to read, and a directory is an ordinary Parquet dataset::

    pyarrow.dataset.dataset(DIR, format="parquet")

The columns (:data:`SCHEMA`; every one required):

==================  =========================  ========================================
``ranges``          fixed_size_list<float32>   the 667 raw ranges at the pose, REP 117
                    [667]                      (``+inf`` nothing in range)
``x``, ``y``        float64                    decision point, metres (REP 103 world)
``yaw``             float64                    radians, counter-clockwise from east
``bearing_deg``     float64                    compass bearing there, clockwise from north
``goal_bearing_deg`` float64                   the goal bearing the record was made for
``sector``          string                     ``N``/``E``/``S``/``W`` of the heading offset
``decision``        string                     ``STRAIGHT``/``LEFT``/``RIGHT``
``label``           string                     ``good``/``bad``
``source``          string                     ``unsupervised``/``expert``/``human``/``policy``
``world_id``        string                     :attr:`selfnav.sim.world.World.world_id`
``seed``            int64                      the seed of the job that made it
``episode``         int64                      run (between resets) it belongs to
``step``            int64                      decision point within that run, from 0
``format``          string                     the format the row was written in
``safe``            fixed_size_list<bool>[3]   branching labels (SPEC section 11), null
                                               when the state was not labelled: whether
                                               STRAIGHT, LEFT, RIGHT has a collision-free
                                               continuation of ``horizon`` more moves
``progress_m``      fixed_size_list<float32>   best progress along the goal bearing
                    [3]                        after each move (metres, NaN if unsafe),
                                               within the run's progress horizon
``horizon``         int64                      ``safe``'s horizon (null: unlabelled)
==================  =========================  ========================================

Version 2 added the last three columns. ``selfnav-records/1`` shards (without
them) are still read: their rows come back with the label columns null, so old
and new shards mix in one directory.

Shards are written atomically (a hidden temporary file, then a rename), so a
killed writer leaves only whole shards, with a CRC-32 on every Parquet page. Files
whose names start with ``.`` or ``_`` are not shards: pyarrow skips them, and the
directory's manifest (``_manifest.json``: the job that wrote it and, from version 2,
every shard with its size and SHA-256) lives there. The readers here check one
shard's structure and checksums and name the file at fault; whether a directory is
complete, unmixed and unchanged is :mod:`selfnav.data.dataset`'s job, the reader
every command uses.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Iterator, Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from selfnav import atomic
from selfnav.frames import sector_names
from selfnav.vocabulary import DECISIONS, SECTORS

#: Format version of the records, stored in every row and in each shard's schema metadata.
FORMAT = "selfnav-records/2"
#: The first version, without branching labels: still read.
FORMAT_V1 = "selfnav-records/1"
READABLE_FORMATS = (FORMAT_V1, FORMAT)
#: The label columns version 2 added, nullable (null: the state was not labelled).
LABEL_COLUMNS = ("safe", "progress_m", "horizon")
#: Beams per scan (the Hokuyo URG-04LX as the paper simulated it).
BEAMS = 667
LABELS = ("good", "bad")
SOURCES = ("unsupervised", "expert", "human", "policy")

#: Schema metadata keys.
FORMAT_KEY = b"selfnav.format"
STATS_KEY = b"selfnav.stats"
#: Name of the manifest file inside a records directory.
MANIFEST_NAME = "_manifest.json"
SHARD_SUFFIX = ".parquet"

_FIELDS_V1 = [
    pa.field("ranges", pa.list_(pa.float32(), BEAMS), nullable=False),
    pa.field("x", pa.float64(), nullable=False),
    pa.field("y", pa.float64(), nullable=False),
    pa.field("yaw", pa.float64(), nullable=False),
    pa.field("bearing_deg", pa.float64(), nullable=False),
    pa.field("goal_bearing_deg", pa.float64(), nullable=False),
    pa.field("sector", pa.string(), nullable=False),
    pa.field("decision", pa.string(), nullable=False),
    pa.field("label", pa.string(), nullable=False),
    pa.field("source", pa.string(), nullable=False),
    pa.field("world_id", pa.string(), nullable=False),
    pa.field("seed", pa.int64(), nullable=False),
    pa.field("episode", pa.int64(), nullable=False),
    pa.field("step", pa.int64(), nullable=False),
    pa.field("format", pa.string(), nullable=False),
]
_LABEL_FIELDS = [
    pa.field("safe", pa.list_(pa.bool_(), 3), nullable=True),
    pa.field("progress_m", pa.list_(pa.float32(), 3), nullable=True),
    pa.field("horizon", pa.int64(), nullable=True),
]
SCHEMA = pa.schema(_FIELDS_V1 + _LABEL_FIELDS, metadata={FORMAT_KEY: FORMAT.encode()})
SCHEMA_V1 = pa.schema(_FIELDS_V1, metadata={FORMAT_KEY: FORMAT_V1.encode()})
COLUMNS = tuple(SCHEMA.names)
_STRING_COLUMNS = [f.name for f in SCHEMA if pa.types.is_string(f.type)]
_SCALAR_COLUMNS = [name for name in COLUMNS if name not in ("ranges", "safe", "progress_m")]

_CATEGORIES = {"sector": SECTORS, "decision": DECISIONS, "label": LABELS, "source": SOURCES}


def _encode(table: pa.Table, compression: str) -> memoryview:
    """Parquet bytes of a validated table, with a CRC-32 checksum on every page (a view
    of pyarrow's buffer: hashed and written without a copy)."""
    sink = pa.BufferOutputStream()
    pq.write_table(
        table,
        sink,
        compression=compression,
        compression_level=1 if compression == "zstd" else None,
        # Floats gain nothing from dictionaries; split bytes compress scans ~25 % better.
        use_dictionary=_STRING_COLUMNS,
        use_byte_stream_split=["ranges.list.element"],
        write_statistics=_SCALAR_COLUMNS,
        write_page_checksum=True,
    )
    return memoryview(sink.getvalue())


def _same_columns(schema: pa.Schema, reference: pa.Schema = SCHEMA) -> bool:
    """Names and types as ``reference`` (nullability and metadata aside)."""
    return schema.names == reference.names and all(
        schema.field(f.name).type.equals(f.type) for f in reference
    )


def _label_arrays(columns: Mapping[str, Any], n: int) -> list[pa.Array]:
    """The label columns from ``safe`` (n, 3), ``progress_m`` (n, 3), ``horizon``; or nulls."""
    given = [c for c in LABEL_COLUMNS if columns.get(c) is not None]
    if not given:
        return [pa.nulls(n, f.type) for f in _LABEL_FIELDS]
    if len(given) != len(LABEL_COLUMNS):
        raise RecordError(f"label columns go together: got {given}, need {list(LABEL_COLUMNS)}")
    safe = np.asarray(columns["safe"])
    progress = np.asarray(columns["progress_m"], dtype=np.float32)
    if safe.shape != (n, 3) or safe.dtype != np.bool_:
        raise RecordError(f"column 'safe': expected booleans of shape ({n}, 3), got {safe.shape}")
    if progress.shape != (n, 3):
        raise RecordError(f"column 'progress_m': expected shape ({n}, 3), got {progress.shape}")
    if not (np.isnan(progress) == ~safe).all():
        raise RecordError("column 'progress_m': must be NaN exactly where a move is not safe")
    horizon = np.asarray(columns["horizon"])
    if horizon.ndim == 0:
        horizon = np.full(n, horizon)
    if horizon.shape != (n,) or horizon.dtype.kind not in "iu" or (horizon < 0).any():
        raise RecordError(f"column 'horizon': expected {n} integers >= 0")
    return [
        pa.FixedSizeListArray.from_arrays(pa.array(safe.reshape(-1)), 3),
        pa.FixedSizeListArray.from_arrays(pa.array(progress.reshape(-1)), 3),
        pa.array(horizon.astype(np.int64), type=pa.int64()),
    ]


def upgrade(table: pa.Table) -> pa.Table:
    """A version-1 table with the label columns added as nulls (other tables unchanged)."""
    if "safe" in table.column_names or not _same_columns(table.schema, SCHEMA_V1):
        return table
    arrays = list(table.columns) + [pa.nulls(table.num_rows, f.type) for f in _LABEL_FIELDS]
    return pa.Table.from_arrays(arrays, schema=SCHEMA)


class RecordError(ValueError):
    """Records that are malformed, or a shard that cannot be read; the message names it."""


# -- building tables -----------------------------------------------------------
def _as_strings(name: str, values: Any, n: int) -> pa.Array:
    if isinstance(values, str):
        values = [values] * n
    arr = pa.array(np.asarray(values, dtype=object) if not isinstance(values, pa.Array) else values)
    if not pa.types.is_string(arr.type):
        arr = arr.cast(pa.string())
    if len(arr) != n:
        raise RecordError(f"column {name!r}: expected {n} values, got {len(arr)}")
    allowed = _CATEGORIES.get(name)
    if allowed is not None:
        bad = set(pc.unique(arr).to_pylist()) - set(allowed)
        if bad:
            raise RecordError(f"column {name!r}: unknown value(s) {sorted(map(str, bad))}")
    return arr


def make_table(columns: Mapping[str, Any]) -> pa.Table:
    """Build and validate a records table from columns (numpy arrays, lists or scalars).

    ``ranges`` is an (n, 667) array; string columns may be a single string that
    applies to every row; ``format`` may be left out, and so may the label columns
    (``safe`` (n, 3) booleans, ``progress_m`` (n, 3), ``horizon``: all or none).
    Raises :class:`RecordError` naming the first column at fault.
    """
    unknown = set(columns) - set(COLUMNS)
    if unknown:
        raise RecordError(f"unknown column(s) {sorted(unknown)}; expected {list(COLUMNS)}")
    missing = [c for c in COLUMNS if c not in columns and c != "format" and c not in LABEL_COLUMNS]
    if missing:
        raise RecordError(f"missing column(s) {missing}")
    ranges = np.asarray(columns["ranges"], dtype=np.float32)
    if ranges.ndim != 2 or ranges.shape[1] != BEAMS:
        raise RecordError(f"column 'ranges': expected shape (n, {BEAMS}), got {ranges.shape}")
    n = ranges.shape[0]
    arrays: list[pa.Array] = [
        pa.FixedSizeListArray.from_arrays(pa.array(ranges.reshape(-1)), BEAMS)
    ]
    for name in COLUMNS[1 : -len(LABEL_COLUMNS)]:
        kind = SCHEMA.field(name).type
        if name == "format":
            values = columns.get("format", FORMAT)
            arr = _as_strings(name, values, n)
            if set(arr.to_pylist()) - {FORMAT}:
                raise RecordError(f"column 'format': only {FORMAT!r} can be written")
            arrays.append(arr)
        elif pa.types.is_string(kind):
            arrays.append(_as_strings(name, columns[name], n))
        else:
            dtype = np.float64 if pa.types.is_floating(kind) else np.int64
            values = np.asarray(columns[name])
            if values.ndim == 0:
                values = np.full(n, values)
            if values.shape != (n,):
                raise RecordError(f"column {name!r}: expected {n} values, got shape {values.shape}")
            if dtype is np.int64 and values.dtype.kind not in "iu":
                raise RecordError(f"column {name!r}: expected integers, got {values.dtype}")
            values = values.astype(dtype)
            if dtype is np.float64 and not np.isfinite(values).all():
                raise RecordError(f"column {name!r}: values must be finite")
            arrays.append(pa.array(values, type=kind))
    arrays += _label_arrays(columns, n)
    return pa.Table.from_arrays(arrays, schema=SCHEMA)


def decision_table(
    ranges: Any,
    poses: Any,
    bearing_deg: Any,
    decisions: Any,
    good: Any,
    *,
    goal_bearing_deg: float,
    source: str,
    world_id: str,
    seed: int,
    episodes: Any,
    steps: Any,
    safe: Any = None,
    progress_m: Any = None,
    horizon: Any = None,
) -> pa.Table:
    """Records from per-decision arrays: the one place sectors and names are derived.

    Args:
        ranges: (n, 667) scans the decisions were taken on.
        poses: (n, 3) ``[x, y, yaw]`` decision points.
        bearing_deg: (n,) compass bearings read there (the sector comes from these).
        decisions: (n,) decision numbers 1..3.
        good: (n,) True for ``good``, False for ``bad``.
        safe, progress_m, horizon: branching labels (see :func:`make_table`), or None.
    """
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    n = len(poses)
    bearing = np.asarray(bearing_deg, dtype=np.float64)
    names = np.array(DECISIONS, dtype=object)
    return make_table(
        {
            "ranges": ranges,
            "x": poses[:, 0],
            "y": poses[:, 1],
            "yaw": poses[:, 2],
            "bearing_deg": bearing,
            "goal_bearing_deg": np.full(n, float(goal_bearing_deg)),
            "sector": sector_names(bearing, goal_bearing_deg) if n else np.empty(0, object),
            "decision": names[np.asarray(decisions, dtype=np.intp) - 1],
            "label": np.where(np.asarray(good, dtype=bool), "good", "bad").astype(object),
            "source": source,
            "world_id": world_id,
            "seed": np.full(n, int(seed), dtype=np.int64),
            "episode": np.asarray(episodes, dtype=np.int64),
            "step": np.asarray(steps, dtype=np.int64),
            "safe": safe,
            "progress_m": progress_m,
            "horizon": horizon,
        }
    )


# -- writing -------------------------------------------------------------------
def write_shard(
    directory: str | os.PathLike,
    table_or_columns: pa.Table | Mapping[str, Any],
    name: str,
    stats: Mapping[str, Any] | None = None,
    compression: str = "zstd",
) -> Path:
    """Write one shard ``DIRECTORY/NAME.parquet`` atomically; returns its path.

    Args:
        directory: the records directory (created if missing).
        table_or_columns: a table with :data:`SCHEMA`, or columns for :func:`make_table`.
        name: shard name without suffix; letters, digits, ``-`` and ``_``, not starting
            with ``.`` or ``_`` (pyarrow would skip it).
        stats: small JSON-able facts about how the shard was made (decisions driven,
            dead ends...), kept in its schema metadata for ``selfnav stats``.
        compression: Parquet codec.
    """
    table = _validated(table_or_columns, name, stats)
    directory = Path(directory)
    final = directory / f"{name}{SHARD_SUFFIX}"
    atomic.write_bytes(final, _encode(table, compression))
    return final


def encode_shard(
    table_or_columns: pa.Table | Mapping[str, Any],
    name: str,
    stats: Mapping[str, Any] | None = None,
    compression: str = "zstd",
) -> memoryview:
    """The bytes of shard ``name`` (validated as :func:`write_shard` does), not yet written.

    Writers that list their shards in a manifest hash these bytes before writing them,
    so the content hash costs no second read of the file.
    """
    return _encode(_validated(table_or_columns, name, stats), compression)


def _validated(
    table_or_columns: pa.Table | Mapping[str, Any], name: str, stats: Mapping[str, Any] | None
) -> pa.Table:
    """The table a shard holds: checked columns, the format and ``stats`` in its metadata."""
    if not name or name[0] in "._" or not all(c.isalnum() or c in "-_" for c in name):
        raise RecordError(f"bad shard name {name!r}")
    table = (
        upgrade(table_or_columns)
        if isinstance(table_or_columns, pa.Table)
        else make_table(table_or_columns)
    )
    if not _same_columns(table.schema):
        raise RecordError(f"shard {name!r}: table does not have the {FORMAT} columns")
    found = (table.schema.metadata or {}).get(FORMAT_KEY, FORMAT.encode())
    if found not in {f.encode() for f in READABLE_FORMATS}:
        raise RecordError(f"shard {name!r}: table is not in the {FORMAT} format")
    try:
        table = pa.Table.from_arrays(table.columns, schema=SCHEMA)
    except pa.ArrowInvalid as exc:
        raise RecordError(f"shard {name!r}: {exc}") from None
    metadata = dict(SCHEMA.metadata)
    if stats is not None:
        metadata[STATS_KEY] = json.dumps(dict(stats), sort_keys=True).encode()
    table = table.replace_schema_metadata(metadata)
    return table


# -- reading -------------------------------------------------------------------
def list_shards(directory: str | os.PathLike) -> list[Path]:
    """Shard files in a records directory, sorted by name (pyarrow's hidden files excluded)."""
    directory = Path(directory)
    if not directory.is_dir():
        raise RecordError(f"{directory}: not a records directory (it does not exist)")
    return sorted(
        p
        for p in directory.iterdir()
        if p.name.endswith(SHARD_SUFFIX) and p.name[0] not in "._" and p.is_file()
    )


def _open(path: Path, content: bytes | None = None) -> pq.ParquetFile:
    """Open a shard (from ``content``, its bytes already read, when given) and check its
    format; every page's CRC-32 is verified as it is read."""
    try:
        source: Any = path if content is None else pa.BufferReader(content)
        handle = pq.ParquetFile(source, page_checksum_verification=True)
    except (pa.ArrowException, OSError) as exc:
        raise RecordError(f"{path}: corrupted or truncated Parquet shard ({exc})") from None
    schema = handle.schema_arrow
    found = (schema.metadata or {}).get(FORMAT_KEY)
    if found not in {f.encode() for f in READABLE_FORMATS}:
        what = found.decode(errors="replace") if found else "none"
        raise RecordError(f"{path}: format {what!r}, expected {FORMAT!r}")
    reference = SCHEMA if found == FORMAT.encode() else SCHEMA_V1
    if not _same_columns(schema, reference):
        raise RecordError(f"{path}: columns do not match the {found.decode()} schema")
    return handle


def shard_stats(path: str | os.PathLike, content: bytes | None = None) -> dict[str, Any]:
    """The ``stats`` a shard was written with (empty if none)."""
    raw = (_open(Path(path), content).schema_arrow.metadata or {}).get(STATS_KEY)
    try:
        stats = json.loads(raw) if raw else {}
    except (ValueError, UnicodeDecodeError):
        raise RecordError(f"{path}: unreadable stats in its metadata") from None
    return stats if isinstance(stats, dict) else {}


def read_shard(
    path: str | os.PathLike, columns: list[str] | None = None, content: bytes | None = None
) -> pa.Table:
    """Read and validate one shard; :class:`RecordError` names the file if it is damaged.

    This checks the shard's own structure and page checksums only; whether it belongs
    to its directory, whole and unchanged, is :mod:`selfnav.data.dataset`'s job.
    """
    path = Path(path)
    if columns is not None:
        unknown = set(columns) - set(COLUMNS)
        if unknown:
            raise RecordError(f"unknown column(s) {sorted(unknown)}; expected {list(COLUMNS)}")
    handle = _open(path, content)
    old = "safe" not in handle.schema_arrow.names
    wanted = columns
    if old and columns is not None:
        wanted = [c for c in columns if c not in LABEL_COLUMNS]
    try:
        table = handle.read(columns=wanted)
    except (pa.ArrowException, OSError, ValueError) as exc:
        raise RecordError(f"{path}: corrupted Parquet shard ({exc})") from None
    if table.num_rows != handle.metadata.num_rows:
        raise RecordError(
            f"{path}: truncated shard ({table.num_rows} of {handle.metadata.num_rows})"
        )
    if old:
        # A version-1 shard: its rows are unlabelled.
        n = table.num_rows
        for f in _LABEL_FIELDS:
            if columns is None or f.name in columns:
                table = table.append_column(f, pa.nulls(n, f.type))
        if columns is not None:
            table = table.select(columns)
        else:
            table = pa.Table.from_arrays(table.columns, schema=SCHEMA)
    return table


def iter_shards(
    directory: str | os.PathLike, columns: list[str] | None = None
) -> Iterator[tuple[Path, pa.Table]]:
    """Each shard's path and table in name order: bounded memory for big directories."""
    for path in list_shards(directory):
        yield path, read_shard(path, columns)


def read_records(directory: str | os.PathLike, columns: list[str] | None = None) -> pa.Table:
    """Every record in a directory, shards in name order, rows in the order written.

    Every shard is validated first; a damaged one raises :class:`RecordError`
    naming it (the others stay readable one by one with :func:`read_shard`). This
    reads whatever shards are there: to read a directory only if it is complete and
    unchanged, use :func:`selfnav.data.dataset.open_dataset` (every command does).
    """
    tables = [table for _, table in iter_shards(directory, columns)]
    if not tables:
        empty = SCHEMA if columns is None else pa.schema([SCHEMA.field(c) for c in columns])
        return empty.empty_table()
    return pa.concat_tables(tables)


def check_shards(directory: str | os.PathLike) -> dict[Path, str | None]:
    """Each shard and the problem with it (``None`` when it reads back whole)."""
    report: dict[Path, str | None] = {}
    for path in list_shards(directory):
        try:
            read_shard(path)
            report[path] = None
        except RecordError as exc:
            report[path] = str(exc)
    return report


def ranges_array(table: pa.Table) -> np.ndarray:
    """The ``ranges`` column as a float32 (n, 667) numpy array."""
    column = table.column("ranges").combine_chunks()
    return column.flatten().to_numpy(zero_copy_only=False).reshape(-1, BEAMS)


def folder_names(table: pa.Table) -> np.ndarray:
    """``<sector>_<decision>`` of each row, the folder it exports to."""
    sector = np.asarray(table.column("sector").to_pylist(), dtype=object)
    decision = np.asarray(table.column("decision").to_pylist(), dtype=object)
    return sector + "_" + decision


# -- manifest ------------------------------------------------------------------
#: Version of ``_manifest.json``: 1 named the job; 2 also lists every shard (name,
#: records, good records, size and SHA-256 of its bytes) so a directory verifies itself.
MANIFEST_VERSION = 2


@dataclass(frozen=True)
class Manifest:
    """What a records directory holds: the job that wrote it, and (version 2) its shards.

    Attributes:
        world_id: :attr:`selfnav.sim.world.World.world_id` of the world collected in.
        mode: ``unsupervised`` or ``expert`` (a collection job), or ``human`` (shards
            appended by ``selfnav drive`` or ``bag import``, no target).
        seed: the job's seed; chunk ``i`` uses ``SeedSequence(seed).spawn`` child ``i``.
        good: target number of good records in the directory (0: no target).
        chunk_good: good records per chunk (one shard per chunk; 0: no chunks).
        options: everything else that changes the records (horizon, depth, ...).
        format: the records' format version.
        shards: one entry per shard written, in the order written (see
            :class:`selfnav.data.dataset.ShardEntry`).
        version: :data:`MANIFEST_VERSION` when written by this selfnav.
    """

    world_id: str
    mode: str
    seed: int
    good: int
    chunk_good: int
    options: dict[str, Any] = field(default_factory=dict)
    format: str = FORMAT
    shards: list[dict[str, Any]] = field(default_factory=list)
    version: int = MANIFEST_VERSION

    def to_json(self) -> str:
        """Canonical JSON text (with :attr:`job_hash`, for people and for a check on read)."""
        data = asdict(self)
        if self.version >= 2:
            data["job_hash"] = self.job_hash
        return json.dumps(data, indent=1, sort_keys=True) + "\n"

    def identity(self) -> dict[str, Any]:
        """The job, without what it has written so far."""
        data = asdict(self)
        del data["shards"], data["version"]
        return data

    @property
    def job_hash(self) -> str:
        """A short hash of :meth:`identity`; every shard of the job carries it in its stats."""
        text = json.dumps(self.identity(), sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def mismatches(self, other: Manifest) -> list[str]:
        """Fields of the job on which two manifests differ, as ``name: this != other``."""
        mine, theirs = self.identity(), other.identity()
        # Shards of every readable version mix in one directory.
        same = {mine["format"], theirs["format"]} <= set(READABLE_FORMATS)
        return [
            f"{k}: {mine[k]!r} != {theirs[k]!r}"
            for k in mine
            if mine[k] != theirs[k] and not (k == "format" and same)
        ]


def write_manifest(directory: str | os.PathLike, manifest: Manifest) -> Path:
    """Write ``_manifest.json`` atomically."""
    return atomic.write_text(Path(directory) / MANIFEST_NAME, manifest.to_json())


_MANIFEST_TYPES = {
    "world_id": str,
    "mode": str,
    "seed": int,
    "good": int,
    "chunk_good": int,
    "options": dict,
    "format": str,
    "shards": list,
    "version": int,
}


def read_manifest(directory: str | os.PathLike) -> Manifest | None:
    """The directory's manifest, ``None`` if it has none; a clear error if it is damaged.

    A manifest without ``version`` is a version-1 one (it lists no shards).
    """
    path = Path(directory) / MANIFEST_NAME
    if not path.exists():
        return None
    try:
        data = json.loads(path.read_bytes().decode("utf-8"))
    except (ValueError, RecursionError, OSError) as exc:
        raise RecordError(f"{path}: not a selfnav manifest ({_short(exc)})") from None
    if not isinstance(data, dict):
        raise RecordError(f"{path}: not a selfnav manifest (not a JSON object)")
    data.setdefault("version", 1)
    for key, kind in _MANIFEST_TYPES.items():
        value = data.get(key)
        if key in data and (not isinstance(value, kind) or isinstance(value, bool)):
            raise RecordError(f"{path}: not a selfnav manifest ({key!r} is not a {kind.__name__})")
    if data["version"] > MANIFEST_VERSION:
        raise RecordError(
            f"{path}: manifest version {data['version']}, written by a newer selfnav "
            f"(this one reads up to {MANIFEST_VERSION})"
        )
    if data.get("format") not in READABLE_FORMATS:
        raise RecordError(
            f"{path}: records format {data.get('format')!r}, this selfnav reads "
            f"{', '.join(READABLE_FORMATS)}"
        )
    written_hash = data.pop("job_hash", None)
    try:
        manifest = Manifest(**data)
    except TypeError as exc:
        raise RecordError(f"{path}: not a selfnav manifest ({exc})") from None
    if written_hash is not None and written_hash != manifest.job_hash:
        raise RecordError(f"{path}: its job_hash does not match the job it names (edited?)")
    return manifest


def _short(exc: BaseException) -> str:
    """An exception's message cut to one short line."""
    text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    return text if len(text) <= 120 else text[:117] + "..."
