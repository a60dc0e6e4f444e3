"""Training sets (SPEC section 6): images drawn from collected records, folder by folder.

A record's *folder* is ``<sector>_<decision>`` (twelve of them). A training set
asks each folder for a number of images (its *quota*); a folder with more good
records than its quota gives a random subset, a folder with fewer gives all of
them and is filled up with the paper's augmentation of randomly chosen ones
(add 0..9 to every lidar pixel below 200). Counts per folder are reported.

The kinds of set:

* ``supervised``: 5,000 images from each of the twelve folders (the paper's
  benchmark, from expert or human records);
* ``biased`` (2x67), bias ``b`` in 0..90 %: for each decision, ``b`` % of its
  20,000 come from the sectors where that decision heads to the goal
  (STRAIGHT: N; LEFT: E and S; RIGHT: W and S; split equally) and the rest
  equally from all four sectors (*interpretation* of the paper's Table A2);
* ``collision-avoidance`` (1x67): 20,000 per decision, equally from all four
  sectors - the same quotas as bias 0.

Everything is drawn from one seeded ``numpy.random.Generator``: the same
records and seed give the same set.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from selfnav.data.dataset import open_dataset
from selfnav.data.images import augment, scan_to_image
from selfnav.decision import Decision
from selfnav.vocabulary import DECISIONS, FOLDERS, SECTORS, folder_name

#: Sectors in which each decision heads (back) towards the goal.
GOAL_SECTORS = {"STRAIGHT": ("N",), "LEFT": ("E", "S"), "RIGHT": ("W", "S")}
#: The paper's size of a training set: images per decision.
PER_DECISION = 20_000
Kind = Literal["supervised", "biased", "collision-avoidance"]


def _split_evenly(total: int, parts: int) -> list[int]:
    base, extra = divmod(total, parts)
    return [base + (1 if i < extra else 0) for i in range(parts)]


def folder_quotas(
    kind: Kind = "collision-avoidance", bias_percent: float = 0.0, per_decision: int = PER_DECISION
) -> dict[str, int]:
    """Images wanted from each of the twelve folders.

    Args:
        kind: ``supervised``, ``biased`` or ``collision-avoidance``.
        bias_percent: for ``biased``, the share (0..100) taken from the goal sectors.
        per_decision: images per decision (20,000 in the paper); the supervised
            set takes a quarter of it from each folder (5,000).
    """
    if per_decision <= 0:
        raise ValueError(f"per_decision must be > 0, got {per_decision}")
    if kind not in ("supervised", "biased", "collision-avoidance"):
        raise ValueError(
            f"unknown training-set kind {kind!r}: expected supervised, biased or "
            "collision-avoidance"
        )
    if not 0 <= bias_percent <= 100:
        raise ValueError(f"bias must be a percentage in 0..100, got {bias_percent}")
    if kind != "biased":
        bias_percent = 0.0
    quotas: dict[str, int] = {}
    for decision in DECISIONS:
        biased = round(per_decision * bias_percent / 100.0)
        even = _split_evenly(per_decision - biased, len(SECTORS))
        goal = dict(
            zip(
                GOAL_SECTORS[decision],
                _split_evenly(biased, len(GOAL_SECTORS[decision])),
                strict=True,
            )
        )
        for sector, n in zip(SECTORS, even, strict=True):
            quotas[folder_name(sector, decision)] = n + goal.get(sector, 0)
    return quotas


@dataclass
class TrainingSet:
    """Images and labels, and what went into them.

    Attributes:
        images: (n, rows, 67) uint8.
        labels: (n,) class index 0..2 (STRAIGHT, LEFT, RIGHT).
        folders: (n,) folder index into ``FOLDERS`` order (sector-major).
        augmented: (n,) whether the image was made by augmentation.
        counts: per folder: ``quota``, ``available`` good records, ``used`` of
            them, ``augmented`` images added.
        summary: a JSON-able description (kind, bias, source, image, seed, counts).
    """

    images: NDArray[np.uint8]
    labels: NDArray[np.int64]
    folders: NDArray[np.int64]
    augmented: NDArray[np.bool_]
    counts: dict[str, dict[str, int]]
    summary: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.labels)

    def table(self) -> str:
        """Counts per folder as a text table (quota, available, used, augmented)."""
        lines = [f"{'folder':<12} {'quota':>7} {'available':>10} {'used':>7} {'augmented':>10}"]
        for name, c in self.counts.items():
            lines.append(
                f"{name:<12} {c['quota']:>7} {c['available']:>10} {c['used']:>7} "
                f"{c['augmented']:>10}"
            )
        total = {
            k: sum(c[k] for c in self.counts.values())
            for k in ("quota", "available", "used", "augmented")
        }
        lines.append(
            f"{'total':<12} {total['quota']:>7} {total['available']:>10} {total['used']:>7} "
            f"{total['augmented']:>10}"
        )
        return "\n".join(lines)


@dataclass(frozen=True)
class RecordIndex:
    """The few columns needed to choose records, and a way to fetch their scans.

    Only ``sector`` and ``decision`` of the matching records are held in memory;
    scans are read for the chosen rows only, so millions of records stay cheap.
    """

    sector: NDArray[np.str_]
    decision: NDArray[np.str_]
    table: Any  # pyarrow.Table, or a verified Dataset, to ``take`` full rows from
    positions: NDArray[np.int64]  # row of each matching record in ``table``

    def fetch(self, rows: NDArray[np.int64]) -> tuple[NDArray, NDArray, NDArray]:
        """Ranges (k, beams) float64, bearings (k,), goal bearings (k,) of chosen records."""
        import pyarrow as pa

        columns = ["ranges", "bearing_deg", "goal_bearing_deg"]
        where = pa.array(self.positions[rows], type=pa.int64())
        if isinstance(self.table, pa.Table):
            taken = self.table.select(columns).take(where)
        else:
            taken = self.table.take(self.positions[rows], columns)
        col = taken.column("ranges").combine_chunks()
        beams = col.type.list_size
        ranges = col.flatten().to_numpy(zero_copy_only=False).reshape(-1, beams)
        bearing = taken.column("bearing_deg").to_numpy()
        goal = taken.column("goal_bearing_deg").to_numpy()
        return ranges.astype(np.float64), bearing, goal


def open_records(
    source: str | Path | Any,
    sources: tuple[str, ...] = ("unsupervised",),
    label: str = "good",
    allow_partial: bool = False,
) -> RecordIndex:
    """Index the ``label`` records of the given sources in a records directory or table.

    A directory is read through :func:`selfnav.data.dataset.open_dataset`: complete,
    listed and verified, or (``allow_partial``) what verifies.
    """
    import pyarrow as pa
    import pyarrow.compute as pc

    meta_columns = ["sector", "decision", "label", "source"]
    if isinstance(source, (str, Path)):
        table: Any = open_dataset(source, allow_partial=allow_partial)
        meta = table.read(meta_columns)
    else:
        table = source
        meta = source.select(meta_columns)
    mask = pc.and_(
        pc.equal(meta["label"], label), pc.is_in(meta["source"], pa.array(list(sources)))
    )
    positions = np.flatnonzero(mask.to_numpy(zero_copy_only=False)).astype(np.int64)
    chosen = meta.take(pa.array(positions, type=pa.int64()))
    sector = np.asarray(chosen.column("sector").to_numpy(zero_copy_only=False), dtype=str)
    decision = np.asarray(chosen.column("decision").to_numpy(zero_copy_only=False), dtype=str)
    return RecordIndex(sector, decision, table, positions)


def build_training_set(
    records: RecordIndex | str | Path | Any,
    rows: int = 2,
    kind: Kind = "collision-avoidance",
    bias_percent: float = 0.0,
    per_decision: int = PER_DECISION,
    seed: int = 0,
    sources: tuple[str, ...] = ("unsupervised",),
    downsampling: Literal["stride", "min"] = "stride",
    quotas: dict[str, int] | None = None,
    allow_partial: bool = False,
) -> TrainingSet:
    """Draw a training set from records (see the module docstring for the kinds).

    ``allow_partial``: read a directory's verified shards even if it is incomplete
    (:func:`selfnav.data.dataset.open_dataset`); what was let through is in
    ``summary["partial_data"]``.

    Raises:
        ValueError: a folder with a quota has no good record at all (nothing to
            augment from); the message names the folder.
    """
    if not isinstance(records, RecordIndex):
        records = open_records(records, sources, allow_partial=allow_partial)
    quotas = quotas or folder_quotas(kind, bias_percent, per_decision)
    rng = np.random.default_rng(seed)
    folder_of = np.char.add(
        np.char.add(records.sector.astype(str), "_"), records.decision.astype(str)
    )
    chosen_rows, augment_rows, counts = [], [], {}
    empty = []
    for name in FOLDERS:
        want = quotas.get(name, 0)
        members = np.flatnonzero(folder_of == name)
        counts[name] = {"quota": want, "available": len(members), "used": 0, "augmented": 0}
        if want == 0:
            continue
        if len(members) == 0:
            empty.append(name)
            continue
        if len(members) >= want:
            picked, extra = rng.choice(members, size=want, replace=False), np.empty(0, np.int64)
        else:
            picked = rng.permutation(members)
            extra = rng.choice(members, size=want - len(members), replace=True)
        counts[name]["used"] = len(picked)
        counts[name]["augmented"] = len(extra)
        chosen_rows.append(picked)
        augment_rows.append(extra)
    if empty:
        raise ValueError(
            f"no good records in folder(s) {', '.join(empty)}: nothing to draw or augment from "
            "(collect more data, or use another source)"
        )
    all_rows = np.concatenate(chosen_rows + augment_rows).astype(np.int64)
    is_aug = np.concatenate(
        [
            np.zeros(sum(len(c) for c in chosen_rows), bool),
            np.ones(sum(len(a) for a in augment_rows), bool),
        ]
    )
    # Fetch each distinct row once, in file order (fast), then index.
    unique, inverse = np.unique(all_rows, return_inverse=True)
    ranges, bearing, goal = records.fetch(unique)
    images_u = _render(ranges, bearing, goal, rows, downsampling)
    images = images_u[inverse]
    images[is_aug] = augment(images[is_aug], rng)
    folder_index = {name: i for i, name in enumerate(FOLDERS)}
    folders = np.array([folder_index[f] for f in folder_of[all_rows]], dtype=np.int64)
    labels = np.array([int(Decision[d]) - 1 for d in records.decision[all_rows]], dtype=np.int64)
    order = rng.permutation(len(labels))
    summary = {
        "kind": kind,
        "bias_percent": float(bias_percent) if kind == "biased" else None,
        "sources": list(sources),
        "image": f"{rows}x{images.shape[-1]}",
        "downsampling": downsampling,
        "per_decision": int(per_decision),
        "images": int(len(labels)),
        "augmented": int(is_aug.sum()),
        "seed": int(seed),
        "counts": counts,
    }
    notes = getattr(records.table, "notes", None)
    if notes:
        summary["partial_data"] = list(notes)
    return TrainingSet(images[order], labels[order], folders[order], is_aug[order], counts, summary)


def _render(ranges, bearing, goal, rows, downsampling) -> NDArray[np.uint8]:
    """Images for records that may carry different goal bearings."""
    out = np.empty((len(ranges), rows, -(-ranges.shape[1] // 10)), dtype=np.uint8)
    for g in np.unique(goal):
        sel = goal == g
        out[sel] = scan_to_image(
            ranges[sel], bearing[sel], float(g), rows=rows, downsampling=downsampling
        )
    return out


@dataclass
class LabelledSet:
    """Images with branching labels (SPEC section 11), for a multi-label network.

    One image can have several good moves, so each carries all three labels.

    Attributes:
        images: (n, rows, 67) uint8.
        safe: (n, 3) whether STRAIGHT, LEFT, RIGHT is safe.
        regret_m: (n, 3) each safe move's best progress minus the best safe move's
            (metres, <= 0; ``NaN`` where the move is not safe).
        summary: a JSON-able description.
    """

    images: NDArray[np.uint8]
    safe: NDArray[np.bool_]
    regret_m: NDArray[np.float32]
    summary: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.safe)


def regret(progress_m: NDArray) -> NDArray[np.float32]:
    """Each move's progress minus the best safe move's (``NaN`` stays ``NaN``)."""
    p = np.asarray(progress_m, dtype=np.float64)
    any_safe = ~np.isnan(p).all(axis=1)
    best = np.full(len(p), np.nan)
    best[any_safe] = np.nanmax(p[any_safe], axis=1)
    return (p - best[:, None]).astype(np.float32)


def labelled_set(
    table: Any,
    rows: int = 2,
    downsampling: Literal["stride", "min"] = "stride",
    seed: int = 0,
) -> LabelledSet:
    """A shuffled :class:`LabelledSet` from records that carry branching labels.

    Raises:
        ValueError: a record without labels (``safe`` null) is in ``table``.
    """
    from selfnav.data.records import ranges_array

    safe_col = table.column("safe")
    if safe_col.null_count:
        raise ValueError(f"{safe_col.null_count} records carry no branching labels")
    n = table.num_rows
    safe = np.asarray(safe_col.combine_chunks().flatten(), dtype=bool).reshape(n, 3)
    progress = (
        table.column("progress_m").combine_chunks().flatten().to_numpy(zero_copy_only=False)
    ).reshape(n, 3)
    ranges = ranges_array(table)
    bearing = table.column("bearing_deg").to_numpy()
    goal = table.column("goal_bearing_deg").to_numpy()
    images = _render(ranges, bearing, goal, rows, downsampling)
    order = np.random.default_rng(seed).permutation(n)
    summary = {
        "kind": "branching",
        "image": f"{rows}x{images.shape[-1]}",
        "downsampling": downsampling,
        "images": int(n),
        "safe_share": [round(float(v), 4) for v in safe.mean(axis=0)] if n else [],
        "no_safe_move": int((~safe.any(axis=1)).sum()),
        "seed": int(seed),
    }
    return LabelledSet(images[order], safe[order], regret(progress)[order], summary)
