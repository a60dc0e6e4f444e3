"""What the integrity checks cost: collection and training throughput with and without them.

Issue 14 allows the checks at most 5 % of collection and of training throughput. Both
baselines run in the same process, on the same data, interleaved with the checked runs:

* **collection**: each chunk of an unsupervised job is walked and scanned once, then
  written twice: as ``selfnav collect`` writes it now (Parquet page CRC-32s, SHA-256 of
  the bytes for the manifest, the manifest rewritten) and as before issue 14
  (``pyarrow.parquet.write_table`` through the atomic publisher, no checksums, no hash).
  Overhead = extra write time over (walk + scan + plain write), the job's whole time
  without checks.
* **training**: a training set is drawn from the same directory through the verified
  reader (manifest, SHA-256 of every shard, page checksums) and through an unchecked
  ``pyarrow.dataset`` index (the reader before issue 14); overhead = extra read time
  over (unchecked read + training), training with the paper profile.

Medians of ``--repeats`` runs.

    .venv/bin/python benchmarks/bench_integrity.py
    .venv/bin/python benchmarks/bench_integrity.py --good 50000 --epochs 2 --repeats 3  # quicker
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path

import pyarrow.parquet as pq

from selfnav import World, atomic
from selfnav.collection import CollectConfig, collect
from selfnav.collection.chunks import collect_chunk
from selfnav.collection.config import shard_name
from selfnav.data import dataset, records
from selfnav.data.training_sets import build_training_set, open_records


def plain_write(directory: Path, table, name: str, stats: dict) -> None:
    """How a shard was written before issue 14 (atomically, flushed to disk), without page
    checksums, hash or listing."""
    table = records._validated(table, name, stats)
    with atomic.atomic_path(directory / f"{name}.parquet") as tmp, open(tmp, "wb") as handle:
        _write_plain(table, handle)


def _write_plain(table, handle) -> None:
    pq.write_table(
        table,
        handle,
        compression="zstd",
        compression_level=1,
        use_dictionary=records._STRING_COLUMNS,
        use_byte_stream_split=["ranges.list.element"],
        write_statistics=records._SCALAR_COLUMNS,
    )


def checked_write(directory: Path, table, name: str, stats: dict, lister) -> None:
    """How ``selfnav collect`` writes a shard now: checksummed, hashed, then listed."""
    lister.add(dataset.write_listed_shard(directory, table, name, stats))


def bench_collection(world: World, config: CollectConfig, root: Path, repeats: int) -> dict:
    work, plain, checked = [], [], []
    for r in range(repeats):
        plain_dir, checked_dir = root / f"plain-{r}", root / f"checked-{r}"
        plain_dir.mkdir()
        checked_dir.mkdir()
        manifest = records.Manifest(
            world.world_id, config.mode, config.seed, config.good, config.chunk_good
        )
        lister = dataset.ShardLister(checked_dir, manifest)
        t_work = t_plain = t_checked = 0.0
        for index in range(len(config.chunk_targets())):
            started = time.perf_counter()
            table, stats = collect_chunk(world, config, index)
            t_work += time.perf_counter() - started
            # Alternate which write goes first, so neither always meets a warmer cache.
            for which in ("plain", "checked") if index % 2 else ("checked", "plain"):
                started = time.perf_counter()
                if which == "plain":
                    plain_write(plain_dir, table, shard_name(index), stats)
                    t_plain += time.perf_counter() - started
                else:
                    checked_write(checked_dir, table, shard_name(index), stats, lister)
                    t_checked += time.perf_counter() - started
        started = time.perf_counter()
        lister.flush()  # the collector's last rewrite, when it stops
        t_checked += time.perf_counter() - started
        work.append(t_work)
        plain.append(t_plain)
        checked.append(t_checked)
    w, p, c = (statistics.median(v) for v in (work, plain, checked))
    return {
        "good": config.good,
        "walk_and_scan_s": round(w, 3),
        "write_plain_s": round(p, 3),
        "write_checked_s": round(c, 3),
        "good_per_s_plain": round(config.good / (w + p), 1),
        "good_per_s_checked": round(config.good / (w + c), 1),
        "overhead_percent": round(100 * (c - p) / (w + p), 2),
    }


def bench_training(data: Path, per_decision: int, epochs: int, repeats: int) -> dict:
    import pyarrow.dataset as ds

    from selfnav.model.spec import ModelSpec
    from selfnav.model.training import profile, train

    shards = [str(p) for p in records.list_shards(data)]
    plain, checked = [], []
    training_set = None
    for _ in range(repeats):
        started = time.perf_counter()
        unchecked = open_records(ds.dataset(shards, format="parquet").to_table())
        build_training_set(unchecked, per_decision=per_decision, kind="biased", bias_percent=30)
        plain.append(time.perf_counter() - started)
        started = time.perf_counter()
        training_set = build_training_set(
            data, per_decision=per_decision, kind="biased", bias_percent=30
        )
        checked.append(time.perf_counter() - started)
    started = time.perf_counter()
    train(training_set, ModelSpec(), profile("paper", epochs=epochs))
    t_train = time.perf_counter() - started
    p, c = statistics.median(plain), statistics.median(checked)
    return {
        "images": len(training_set),
        "epochs": epochs,
        "read_plain_s": round(p, 3),
        "read_checked_s": round(c, 3),
        "train_s": round(t_train, 2),
        "overhead_percent": round(100 * (c - p) / (p + t_train), 2),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--good", type=int, default=200_000, help="good records collected")
    parser.add_argument("--per-decision", type=int, default=20_000, help="training images")
    parser.add_argument("--epochs", type=int, default=20, help="training epochs (paper: 20)")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    world = World.generate(seed=0)
    config = CollectConfig(good=args.good, seed=0)
    collect_chunk(world, CollectConfig(good=100, seed=0), 0)  # compile the kernels first
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        result = {"collection": bench_collection(world, config, root, args.repeats)}
        data = root / "data"
        collect(world, config, data)
        result["training"] = bench_training(data, args.per_decision, args.epochs, args.repeats)
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
