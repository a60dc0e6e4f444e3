"""Per-decision inference: the compiled batch-1 forward pass against the numpy path.

    python benchmarks/bench_inference.py MODEL_DIR

Prints whether the compiled and numpy paths agree on 300 scans of the default arena,
then medians of 7 x 3,000 calls: the compiled single-image logits, the numpy path on a
batch of one (the baseline, in the same process), ``decide()`` and ``image()``.
"""

from __future__ import annotations

import argparse
import statistics
import timeit

import numpy as np

from selfnav import Simulator, World
from selfnav.controllers.cnn import CNNController

CALLS = 3000


def median_us(call) -> float:
    """Median microseconds per call over 7 repeats of :data:`CALLS` calls."""
    return statistics.median(t / CALLS * 1e6 for t in timeit.repeat(call, number=CALLS, repeat=7))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("model", help="a model directory")
    args = parser.parse_args()
    controller = CNNController(args.model)
    net = controller.model.numpy_net()
    sim = Simulator(World.generate(seed=0), seed=0)
    scans, bearings = [], []
    for _ in range(300):
        sim.reset()
        scans.append(sim.scan())
        bearings.append(sim.bearing_deg)
    images = np.stack([controller.image(s, b) for s, b in zip(scans, bearings, strict=True)])
    one_by_one = np.stack([net.logits(image) for image in images]).argmax(1)
    agree = float((one_by_one == net.logits(images).argmax(1)).mean())
    print(f"compiled and numpy paths agree on {agree:.1%} of {len(images)} decisions")
    image, batch_of_one, scan, bearing = images[0], images[:1], scans[0], bearings[0]
    print(f"one image, compiled:        {median_us(lambda: net.logits(image)):7.1f} us")
    print(f"numpy path, batch of one:   {median_us(lambda: net.logits(batch_of_one)):7.1f} us")
    print(
        f"decide() from 667 ranges:   {median_us(lambda: controller.decide(scan, bearing)):7.1f} us"
    )
    print(
        f"image() from 667 ranges:    {median_us(lambda: controller.image(scan, bearing)):7.1f} us"
    )


if __name__ == "__main__":
    main()
