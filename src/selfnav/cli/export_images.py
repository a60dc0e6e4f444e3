"""``selfnav export-images``: records as the paper's twelve folders of PNG images.

``<sector>_<decision>/`` folders (``N_STRAIGHT/`` ... ``W_RIGHT/``) of 1x67 or
2x67 greyscale PNGs, the layout torchvision's ``ImageFolder`` and MATLAB's
``imageDatastore`` read. ``--fill N`` tops each short folder up to N images
with the paper's augmentation (SPEC section 4) and reports how many it made.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path
from typing import get_args

import numpy as np

from selfnav.cli.args import allow_partial_argument, output_path, positive_int, report_partial
from selfnav.data.images import Downsample
from selfnav.data.records import LABELS


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "export-images",
        help="write records as the twelve <sector>_<decision>/ folders of PNG images",
        description="Write the good (or --label bad) records of a records directory as PNG "
        "images in twelve <sector>_<decision>/ folders under --out; --fill N tops up short "
        "folders to N images with the paper's augmentation.",
    )
    p.add_argument("data", type=Path, metavar="DATA", help="records directory")
    p.add_argument("--image", choices=("1x67", "2x67"), default="2x67", help="image kind (2x67)")
    p.add_argument(
        "--out", type=output_path, required=True, metavar="DIR", help="new or empty directory"
    )
    p.add_argument("--fill", type=positive_int, metavar="N", help="top short folders up to N")
    p.add_argument("--label", choices=LABELS, default="good", help="records to export")
    p.add_argument(
        "--downsampling", choices=get_args(Downsample), default="stride", help="67 of 667 beams"
    )
    p.add_argument("--seed", type=int, default=0, help="augmentation seed (0)")
    allow_partial_argument(p)
    p.set_defaults(func=run)


def _save(folder: Path, name: str, image: np.ndarray) -> None:
    from PIL import Image

    Image.fromarray(np.ascontiguousarray(image, dtype=np.uint8)).save(folder / name)


#: Augmented images made and saved per block (bounds memory whatever --fill is).
FILL_BLOCK = 65_536
#: Disk one PNG file takes, at most (a filesystem block; the PNG itself is ~100 bytes).
PNG_DISK_BYTES = 4096


def run(args: argparse.Namespace) -> int:
    from selfnav import atomic, vocabulary
    from selfnav.data.dataset import open_dataset
    from selfnav.resources import check_disk

    out: Path = args.out
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise ValueError(f"--out {out}: exists and is not an empty directory")
    dataset = open_dataset(args.data, allow_partial=args.allow_partial)
    report_partial("export-images", dataset.notes)
    files = dataset.records + len(vocabulary.FOLDERS) * (args.fill or 0)
    check_disk(out.parent, files * PNG_DISK_BYTES, f"export-images (up to {files:,} PNGs)", files)
    # Built beside --out under a hidden name and published whole: a failed or killed
    # export leaves --out as it was (nothing, or the empty folder).
    built = atomic.temporary_name(out)
    try:
        report = _export(dataset, built, args)
        atomic.write_json(
            built / "export.json",
            {
                "data": str(args.data),
                "image": args.image,
                "partial": dataset.notes,
                "folders": report,
            },
        )
        atomic.publish_directory(built, out)
    except BaseException:
        shutil.rmtree(built, ignore_errors=True)
        raise
    total = sum(f["images"] for f in report.values())
    made_total = sum(f["augmented"] for f in report.values())
    print(json.dumps({"out": str(out), "images": total, "augmented": made_total, **report}))
    return 0


def _export(dataset, out: Path, args: argparse.Namespace) -> dict[str, dict[str, int]]:
    """Write the images of ``dataset`` under ``out``; the count of each folder."""
    import pyarrow.compute as pc

    from selfnav import vocabulary
    from selfnav.data import records
    from selfnav.data.images import augment, image_width, scan_to_image

    rows = 1 if args.image == "1x67" else 2
    folders = {name: out / name for name in vocabulary.FOLDERS}
    for folder in folders.values():
        folder.mkdir(parents=True, exist_ok=True)
    counts = dict.fromkeys(vocabulary.FOLDERS, 0)
    columns = ["ranges", "bearing_deg", "goal_bearing_deg", "sector", "decision", "label"]
    for path, table, _ in dataset.iter_tables(columns):
        table = table.filter(pc.equal(table.column("label"), args.label))
        if table.num_rows == 0:
            continue
        ranges = records.ranges_array(table)
        bearing = table.column("bearing_deg").to_numpy()
        goal = table.column("goal_bearing_deg").to_numpy()
        names = records.folder_names(table)
        images = np.empty((table.num_rows, rows, image_width(ranges.shape[1])), dtype=np.uint8)
        for g in np.unique(goal):
            sel = goal == g
            images[sel] = scan_to_image(
                ranges[sel], bearing[sel], float(g), rows=rows, downsampling=args.downsampling
            )
        stem = path.name[: -len(records.SHARD_SUFFIX)]
        for i in range(table.num_rows):
            _save(folders[names[i]], f"{stem}-{i:07d}.png", images[i])
            counts[names[i]] += 1
    report: dict[str, dict[str, int]] = {
        name: {"images": n, "augmented": 0} for name, n in counts.items()
    }
    if args.fill:
        rng = np.random.default_rng(args.seed)
        for name, n in counts.items():
            if n >= args.fill:
                continue
            if n == 0:
                print(f"export-images: {name} is empty, nothing to augment", file=sys.stderr)
                continue
            sources = _load(sorted(folders[name].glob("*.png")))
            extra = args.fill - n
            for start in range(0, extra, FILL_BLOCK):
                size = min(FILL_BLOCK, extra - start)
                made = augment(sources[rng.integers(0, n, size=size)], rng)
                for j in range(size):
                    _save(folders[name], f"aug-{start + j:07d}.png", made[j])
            report[name] = {"images": args.fill, "augmented": extra}
    return report


def _load(paths: list[Path]) -> np.ndarray:
    from PIL import Image

    return np.stack([np.asarray(Image.open(p).convert("L")) for p in paths])
