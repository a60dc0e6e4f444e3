"""``selfnav train``: a training set from collected records, then the CNN, into a model directory.

The set's kind follows the paper: ``--bias B`` gives a biased set (SPEC section
6, meant for 2x67), expert or human records give the supervised set (5,000 per
folder), unsupervised records the collision-avoidance set. The model directory
holds ``weights.safetensors``, ``model.json``, ``curves.csv`` and ``curves.png``
(the paper's Figure A2).
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path
from typing import get_args

from selfnav.cli.args import (
    allow_partial_argument,
    config_argument,
    output_path,
    percent,
    positive_float,
    positive_int,
    report_partial,
)
from selfnav.data.images import Downsample
from selfnav.data.records import SOURCES
from selfnav.data.training_sets import PER_DECISION, Kind
from selfnav.model.training import DEFAULT_ENGINE, ENGINES, PROFILES, TrainConfig
from selfnav.resources import check_memory
from selfnav.vocabulary import DECISIONS


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "train",
        help="train the navigation CNN on collected records",
        description="Draw a training set (SPEC section 6) from the Parquet records in DATA and "
        "train the SPEC section 7 CNN on it; writes a model directory for "
        "`selfnav evaluate` and selfnav.load_controller.",
    )
    p.add_argument("data", type=Path, metavar="DATA", help="directory of Parquet records")
    p.add_argument("--image", choices=("1x67", "2x67"), required=True, help="image type")
    p.add_argument(
        "--out", type=output_path, required=True, metavar="MODEL", help="new model directory"
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="replace an existing --out (a model, or any non-empty folder); the old one "
        "stays as it was until the new model is complete",
    )
    allow_partial_argument(p)
    p.add_argument(
        "--bias", type=percent, metavar="B", help="biased set: percent from goal sectors"
    )
    p.add_argument(
        "--source", choices=SOURCES, default="unsupervised", help="records to use (unsupervised)"
    )
    p.add_argument(
        "--kind",
        choices=get_args(Kind),
        help="override the training-set kind the other options imply",
    )
    p.add_argument("--profile", choices=tuple(PROFILES), default="paper", help="(paper)")
    config_argument(p, TrainConfig, "seed", type=int, help="set, split, weights, shuffling")
    p.add_argument(
        "--per-decision",
        type=positive_int,
        default=PER_DECISION,
        help=f"images per decision ({PER_DECISION})",
    )
    p.add_argument("--downsampling", choices=get_args(Downsample), default="stride")
    p.add_argument("--epochs", type=positive_int, help="override the profile's epochs")
    p.add_argument("--learning-rate", type=positive_float, help="override the learning rate")
    p.add_argument("--batch-size", type=positive_int, help="override the mini-batch size")
    config_argument(p, TrainConfig, "threads", type=positive_int)
    p.add_argument(
        "--engine",
        choices=ENGINES,
        default=DEFAULT_ENGINE,
        help=f"how gradients are computed: handwritten is faster, rounds differently "
        f"({DEFAULT_ENGINE})",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


#: Memory a training image's pixel takes while training: the uint8 image, its float32
#: centred copies (numpy and torch), batches and augmentation: an estimate, rounded up.
BYTES_PER_PIXEL = 12


def check_out(out: Path, data: Path, force: bool) -> None:
    """Refuse an ``--out`` that would overwrite something by surprise, before any work."""
    from selfnav.data.records import MANIFEST_NAME
    from selfnav.model.store import is_model_dir

    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out}: exists and is a file, not a model directory")
    resolved, data_dir = out.resolve(), data.resolve()
    if resolved == data_dir or data_dir in resolved.parents:
        raise ValueError(f"--out {out}: inside the records directory {data}; choose another")
    if not out.exists() or not any(out.iterdir()) or force:
        return
    if (out / MANIFEST_NAME).exists() or any(out.glob("*.parquet")):
        raise ValueError(f"--out {out}: a records directory; choose another (or --force)")
    what = "holds a model" if is_model_dir(out) else "is not empty"
    raise ValueError(f"--out {out}: {what}; pass --force to replace it, or choose another")


def run(args: argparse.Namespace) -> int:
    from selfnav import atomic
    from selfnav.data.training_sets import build_training_set
    from selfnav.model.spec import ModelSpec
    from selfnav.model.training import profile, train_and_save

    check_out(args.out, args.data, args.force)
    config = profile(
        args.profile,
        epochs=args.epochs,
        learning_rate=args.learning_rate,
        batch_size=args.batch_size,
        threads=args.threads,
        seed=args.seed,
    )
    try:
        import torch  # noqa: F401
    except ImportError:
        raise ValueError(
            "training needs PyTorch: pip install 'selfnav[train]' (or torch==2.x CPU build)"
        ) from None
    kind: Kind = args.kind or (
        "biased"
        if args.bias is not None
        else "supervised"
        if args.source in ("expert", "human")
        else "collision-avoidance"
    )
    spec = ModelSpec.from_image_type(args.image, downsampling=args.downsampling)
    images = len(DECISIONS) * args.per_decision
    check_memory(
        images * spec.rows * spec.width * BYTES_PER_PIXEL,
        f"--per-decision {args.per_decision:,} ({images:,} {spec.image_type} images)",
    )
    data = build_training_set(
        args.data,
        rows=spec.rows,
        kind=kind,
        bias_percent=args.bias or 0.0,
        per_decision=args.per_decision,
        seed=args.seed,
        sources=(args.source,),
        downsampling=args.downsampling,
        allow_partial=args.allow_partial,
    )
    report_partial("train", data.summary.get("partial_data", []))
    print(f"training set: {kind}, {args.source} records, {len(data)} {spec.image_type} images")
    print(data.table())
    # Built under a hidden name beside --out and published whole: a failed run (or a
    # full disk) leaves an existing --out as it was.
    built = atomic.temporary_name(args.out)
    try:
        train_and_save(
            data,
            spec,
            built,
            config,
            progress=not args.quiet,
            extra_metadata={
                "profile": args.profile,
                "records": str(args.data),
                "partial_data": data.summary.get("partial_data", []),
                "engine": args.engine,
            },
            engine=args.engine,
        )
        from selfnav.model.training import read_curves_csv
        from selfnav.viz.plots import plot_curves

        plot_curves(
            read_curves_csv(built / "curves.csv"),
            built / "curves.png",
            title=f"{spec.image_type} CNN, {kind} set, seed {config.seed}",
        )
        out = atomic.publish_directory(built, args.out)
    except BaseException:
        shutil.rmtree(built, ignore_errors=True)
        raise
    from selfnav.model.store import load_model

    t = load_model(out).metadata["training"]
    val = t["final_val_accuracy"]
    print(
        f"trained in {t['seconds']:.1f} s: training accuracy {t['final_train_accuracy']:.3f}, "
        f"validation accuracy {'n/a' if val is None else f'{val:.3f}'}"
    )
    print(f"wrote {out}/ (weights.safetensors, model.json, curves.csv, curves.png)")
    return 0
