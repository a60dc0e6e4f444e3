"""``selfnav stats``: what a records directory holds, in numbers and in a picture.

Counts per folder, good and bad records, the collector's dead-end and
collision rates, decisions driven per good record (from the facts each shard
keeps in its metadata), and with ``--png`` the coverage: a histogram of the
heading offsets of the good records and the twelve folder counts.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from selfnav.cli.args import allow_partial_argument, report_partial


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "stats",
        help="counts, rates and coverage of a records directory",
        description="Summarise a records directory: good records per <sector>_<decision> "
        "folder, good/bad and dead-end rates, decisions per good record; --png draws the "
        "heading coverage and the folder counts.",
    )
    p.add_argument("data", type=Path, metavar="DATA", help="records directory")
    p.add_argument("--png", type=Path, metavar="P", help="draw the coverage picture here")
    allow_partial_argument(p)
    p.set_defaults(func=run)


def summarise(data: Path, allow_partial: bool = False) -> tuple[dict[str, Any], np.ndarray]:
    """The summary of a verified records directory, and the good records' heading offsets
    (deg)."""
    import pyarrow.compute as pc

    from selfnav import vocabulary
    from selfnav.data import records
    from selfnav.data.dataset import open_dataset
    from selfnav.frames import heading_offset_deg

    folders = dict.fromkeys(vocabulary.FOLDERS, 0)
    good = bad = 0
    sources: dict[str, int] = {}
    totals: dict[str, int] = {}
    worlds: dict[str, int] = {}
    offsets = []
    dataset = open_dataset(data, allow_partial=allow_partial)
    columns = ["bearing_deg", "goal_bearing_deg", "sector", "decision", "label", "source"]
    for _, table, stats in dataset.iter_tables([*columns, "world_id"]):
        for key, value in stats.items():
            if isinstance(value, int) and key not in ("chunk", "records"):
                totals[key] = totals.get(key, 0) + value
        is_good = pc.equal(table.column("label"), "good").to_numpy(zero_copy_only=False)
        good += int(is_good.sum())
        bad += int((~is_good).sum())
        for column, tally in (("source", sources), ("world_id", worlds)):
            values, n = np.unique(
                table.column(column).to_numpy(zero_copy_only=False), return_counts=True
            )
            for v, k in zip(values.tolist(), n.tolist(), strict=True):
                tally[str(v)] = tally.get(str(v), 0) + int(k)
        kept = table.filter(_mask(is_good))
        names, counts = np.unique(records.folder_names(kept).astype(str), return_counts=True)
        for name, n in zip(names, counts, strict=True):
            folders[str(name)] += int(n)
        bearing = kept.column("bearing_deg").to_numpy()
        offsets.append(heading_offset_deg(bearing - kept.column("goal_bearing_deg").to_numpy()))
    decisions = totals.get("decisions", 0)
    episodes = totals.get("episodes", 0)
    manifest = dataset.manifest
    summary: dict[str, Any] = {
        "data": str(data),
        "job": (
            {
                "mode": manifest.mode,
                "seed": manifest.seed,
                "world_id": manifest.world_id,
                "good_target": manifest.good,
            }
            if manifest is not None
            else None
        ),
        "verified": not dataset.partial,
        "partial": list(dataset.notes),
        "shards": len(dataset.entries),
        "records": good + bad,
        "good": good,
        "bad": bad,
        "good_rate": round(good / (good + bad), 6) if good + bad else None,
        "sources": sources,
        "world_ids": worlds,
        "decisions": decisions,
        "decisions_per_good": round(decisions / good, 4) if good and decisions else None,
        "episodes": episodes,
        "dead_ends": totals.get("dead_ends"),
        "dead_end_rate": (
            round(totals["dead_ends"] / episodes, 6) if "dead_ends" in totals and episodes else None
        ),
        "collision_rate": (
            round(totals.get("collisions", 0) / decisions, 6) if decisions else None
        ),
        "goal_arrivals": totals.get("goal_arrivals"),
        "folders": folders,
    }
    return summary, np.concatenate(offsets) if offsets else np.empty(0)


def _mask(mask: np.ndarray):
    """A numpy boolean mask as a pyarrow array (for ``Table.filter``)."""
    import pyarrow as pa

    return pa.array(mask, type=pa.bool_())


def draw(summary: dict[str, Any], offsets: np.ndarray, png: Path) -> Path:
    """Heading coverage and folder counts as one picture."""
    from selfnav.viz.plots import new_figure, save_png

    fig = new_figure((11, 4))
    left, right = fig.subplots(1, 2)
    bins = np.arange(-180, 181, 10)
    left.hist(offsets, bins=bins, color="#4c72b0")
    for edge in (-160, -20, 20, 160):
        left.axvline(edge, color="grey", lw=0.8, ls="--")
    left.set_xlabel("heading offset from goal, deg (sectors: W < -20 < N < 20 < E)")
    left.set_ylabel("good records")
    left.set_title("heading coverage")
    names = list(summary["folders"])
    right.bar(range(len(names)), [summary["folders"][n] for n in names], color="#55a868")
    right.set_xticks(range(len(names)), names, rotation=60, ha="right", fontsize=8)
    right.set_ylabel("good records")
    right.set_title(f"folders ({summary['good']} good, {summary['bad']} bad)")
    return save_png(fig, png)


def run(args: argparse.Namespace) -> int:
    summary, offsets = summarise(args.data, args.allow_partial)
    report_partial("stats", summary["partial"])
    if args.png:
        draw(summary, offsets, args.png)
        summary["png"] = str(args.png)
    print(json.dumps(summary))
    return 0
