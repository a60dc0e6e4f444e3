"""The compiled forward pass against another commit's (issue 13): same logits, and time.

    git show f6dc386:src/selfnav/model/fused.py > /tmp/fused_before.py
    python benchmarks/bench_fused_versions.py MODEL_DIR /tmp/fused_before.py

Loads that file's ``FusedForward`` with this checkout's folded weights, checks that both
give bit-identical float32 logits on 3,000 images of scans from three worlds (random
poses, compass and goal bearings), then prints the median and lowest CPU microseconds
per batch-1 forward pass over 9 rounds of 3,000 calls, alternating the two in one
process (the old one first in each round), and the load average before and after.
"""

from __future__ import annotations

import argparse
import importlib
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from selfnav import Simulator, World
from selfnav.controllers.cnn import CNNController


def images(controller: CNNController, n_worlds: int = 3, per_world: int = 1000) -> list:
    """Images of random free poses' scans with random compass and goal bearings."""
    rng = np.random.default_rng(1)
    out = []
    for seed in range(n_worlds):
        world = World.generate(seed=seed)
        poses: list[np.ndarray] = []
        while len(poses) < per_world:
            p = rng.uniform([1, 1, -np.pi], [world.width - 1, world.length - 1, np.pi])
            if world.is_free(p[:2], 0.35):
                poses.append(p)
        for scan in Simulator(world, seed=0).scan_many(np.array(poses)):
            out.append(controller.image(scan, rng.uniform(0, 360), rng.uniform(0, 360)))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("model", help="a model directory")
    parser.add_argument("before", help="another commit's selfnav/model/fused.py")
    args = parser.parse_args()
    # Imported by name from its folder, so numba's cache of it can find it again.
    path = Path(args.before).resolve()
    sys.path.insert(0, str(path.parent))
    before = importlib.import_module(path.stem)
    print(f"load average before: {os.getloadavg()[0]:.1f}")
    net = CNNController(args.model).model.numpy_net()
    old = before.FusedForward(
        net.spec.rows,
        net.spec.width,
        (net._w1_, net._w1_ // 2),
        (net._k1, net._b1, net._k2, net._b2, net._k3, net._b3, net._fc, net._fcb),
        net._take1,
    )
    ims = images(CNNController(args.model))
    new_logits = np.stack([net.logits(im) for im in ims])
    old_logits = np.stack([old(im) for im in ims])
    same = np.array_equal(new_logits.view(np.uint32), old_logits.view(np.uint32))
    print(f"bit-identical logits on {len(ims)} images: {same}")
    calls = {"before": old, "this checkout": net.logits}
    cpu: dict[str, list[float]] = {k: [] for k in calls}
    for _ in range(9):
        for label, call in calls.items():
            start = time.process_time()
            for im in ims:
                call(im)
            cpu[label].append((time.process_time() - start) / len(ims) * 1e6)
    for label, values in cpu.items():
        print(
            f"{label:14} batch-1 forward: median {statistics.median(values):6.2f} us CPU "
            f"(lowest {min(values):6.2f})"
        )
    print(f"load average after: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
