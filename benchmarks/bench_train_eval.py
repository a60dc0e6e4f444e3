"""Benchmarks of the CNN path (issue 4): paper-profile training, decision latency, evaluation.

Targets on the project's 2-core machine:

* training the paper profile (20 epochs, batch 128, lr 1e-4) on a 60,000-image
  set: <= 60 s;
* one decision of the torch-free (numpy) path, batch 1: <= 50 us;
* a 9,999-decision evaluation of a CNN controller: <= 10 s.

Run::

    python benchmarks/bench_train_eval.py [--repeats 3] [--epochs 20] [--threads 1]

Prints medians (and the CPU time of training, which shows contention from other
processes: wall time well above CPU time / threads means a busy machine).
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
import timeit
from pathlib import Path

import numpy as np

from selfnav import Simulator, World, yaw_to_bearing_deg
from selfnav.controllers.cnn import CNNController
from selfnav.data.images import scan_to_image
from selfnav.data.training_sets import TrainingSet
from selfnav.evaluation.rollout import drive
from selfnav.model import ModelSpec
from selfnav.model.onnx import OnnxNet, export_onnx
from selfnav.model.training import profile, train, train_and_save


def realistic_set(world: World, n: int, rows: int, seed: int = 0) -> TrainingSet:
    """``n`` images from scans at random free poses (labels random: speed does not care)."""
    rng = np.random.default_rng(seed)
    sim = Simulator(world, seed=seed)
    poses = []
    while len(poses) < n:
        batch = rng.uniform([0, 0, -np.pi], [world.width, world.length, np.pi], (n, 3))
        poses.extend(p for p in batch if world.is_free(p[:2], 0.35))
    poses = np.array(poses[:n])
    scans = sim.scan_many(poses)
    images = scan_to_image(scans, yaw_to_bearing_deg(poses[:, 2]), 0.0, rows=rows)
    labels = rng.integers(0, 3, n)
    z = np.zeros(n, dtype=np.int64)
    return TrainingSet(images, labels, z, z.astype(bool), {}, {"kind": "benchmark"})


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--epochs", type=int, default=20, help="paper profile: 20")
    parser.add_argument("--images", type=int, default=60_000)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--skip-training", action="store_true")
    args = parser.parse_args()

    world = World.generate(seed=0)
    data = realistic_set(world, args.images, rows=2)
    spec = ModelSpec(rows=2)
    config = profile("paper", epochs=args.epochs, threads=args.threads)

    if not args.skip_training:
        walls, cpus = [], []
        for _ in range(args.repeats):
            wall, cpu = time.perf_counter(), time.process_time()
            train(data, spec, config)
            walls.append(time.perf_counter() - wall)
            cpus.append(time.process_time() - cpu)
        print(
            f"train paper profile, {args.images} images, {args.epochs} epochs, "
            f"{args.threads} threads: median {statistics.median(walls):.1f} s wall "
            f"({statistics.median(cpus):.1f} s CPU)  [target <= 60 s]"
        )

    with tempfile.TemporaryDirectory() as tmp:
        small = realistic_set(world, 3000, rows=2, seed=1)
        model_dir = train_and_save(
            small, spec, Path(tmp) / "m", profile("quick", epochs=1, threads=args.threads)
        )
        controller = CNNController(model_dir)
        net = controller.model.numpy_net()
        sim = Simulator(world, seed=0)
        scan, bearing = sim.scan(), sim.bearing_deg
        image = controller.image(scan, bearing)
        n = 5000
        forward = [
            t / n * 1e6 for t in timeit.repeat(lambda: net.logits(image), number=n, repeat=7)
        ]
        batch_of_one = image[None]  # the numpy matrix-product path, as before the fused kernel
        numpy_path = [
            t / n * 1e6 for t in timeit.repeat(lambda: net.logits(batch_of_one), number=n, repeat=7)
        ]
        decide = [
            t / n * 1e6
            for t in timeit.repeat(lambda: controller.decide(scan, bearing), number=n, repeat=7)
        ]
        print(
            f"batch-1 forward pass (compiled, NumpyCNN.logits of one image): "
            f"median {statistics.median(forward):.1f} us [target <= 20 us]"
        )
        print(
            f"  baseline, the numpy path on a batch of one: "
            f"median {statistics.median(numpy_path):.1f} us"
        )
        print(
            f"numpy decide() from 667 ranges (image + checks + forward): "
            f"median {statistics.median(decide):.1f} us"
        )
        onnx_file = export_onnx(controller.model, Path(tmp) / "m.onnx")
        onnx_net = OnnxNet(onnx_file)
        onnx_forward = [
            t / n * 1e6
            for t in timeit.repeat(lambda: onnx_net.probabilities(image), number=n, repeat=7)
        ]
        print(
            f"onnxruntime batch-1 forward pass (1 thread): "
            f"median {statistics.median(onnx_forward):.1f} us"
        )

        evals = []
        for seed in range(args.repeats):
            sim = Simulator(world, seed=seed)
            start = time.perf_counter()
            drive(sim, controller, 9999)
            evals.append(time.perf_counter() - start)
        print(
            f"9,999-decision evaluation of a CNN controller: "
            f"median {statistics.median(evals):.2f} s "
            f"[target <= 10 s]"
        )


if __name__ == "__main__":
    main()
