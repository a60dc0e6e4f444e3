"""Per-decision inference (issue 13): the compiled paths against the numpy path they replace.

    python benchmarks/bench_inference.py MODEL_DIR

Checks that the compiled and numpy paths decide alike on 300 scans of the default
arena, then prints medians of 7 repeats over those 300 scans (a different scan each
call, as on the robot), in wall and CPU microseconds per call (CPU time shows
contention: wall well above CPU means a busy machine):

* the batch-1 forward pass: compiled (``NumpyCNN.logits`` of one image) and, as the
  baseline, the numpy matrix-product path on a batch of one;
* ``decide()`` from 667 ranges: the compiled decision (checks, pixels, network, head,
  rule in one call) and, as the baseline, the numpy path it replaces
  (``scan_to_image``, the numpy network on a batch of one, the decision rule);
* ``decide_many()`` of 5 scans at once, per scan (what lockstep evaluation runs).
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from selfnav import Simulator, World, scan_to_image
from selfnav.controllers.cnn import CNNController
from selfnav.frames import heading_offset_deg

REPEATS = 7


def median_us(call, items: list, per_call: int = 1) -> tuple[float, float]:
    """Median wall and CPU microseconds per item of ``call(item)`` over ``items``."""
    call(items[0])
    walls, cpus = [], []
    for _ in range(REPEATS):
        wall, cpu = time.perf_counter(), time.process_time()
        for item in items:
            call(item)
        walls.append((time.perf_counter() - wall) / len(items) / per_call * 1e6)
        cpus.append((time.process_time() - cpu) / len(items) / per_call * 1e6)
    return statistics.median(walls), statistics.median(cpus)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("model", help="a model directory")
    args = parser.parse_args()
    controller = CNNController(args.model)
    net = controller.model.numpy_net()
    spec = controller.spec
    world = World.generate(seed=0)
    sim = Simulator(world, seed=0)
    rng = np.random.default_rng(0)
    poses: list[np.ndarray] = []
    while len(poses) < 300:
        p = rng.uniform([1, 1, -np.pi], [world.width - 1, world.length - 1, np.pi])
        if world.is_free(p[:2], 0.35):
            poses.append(p)
    scans = list(sim.scan_many(np.array(poses)))
    bearings = [float((90 - np.degrees(p[2])) % 360) for p in poses]
    scenes = list(zip(scans, bearings, strict=True))
    images = [controller.image(s, b) for s, b in scenes]

    def numpy_decide(scene) -> int:
        """The numpy path ``decide()`` ran before the compiled one."""
        scan, bearing = scene
        image = scan_to_image(scan, bearing, 0.0, rows=spec.rows, downsampling=spec.downsampling)
        p = net.outputs(image[None]).astype(float)
        factors = None
        if controller.output_bias:
            off = float(heading_offset_deg(bearing, 0.0))
            factors = controller.bias_table.factors(off, controller.output_bias)
        return int(controller._pick(p, factors)[0]) + 1

    compiled = [int(controller.decide(s, b)) for s, b in scenes]
    agree = np.mean(np.array(compiled) == np.array([numpy_decide(s) for s in scenes]))
    print(f"compiled and numpy decide() agree on {agree:.1%} of {len(scenes)} scans")
    five = [
        (np.stack(scans[k : k + 5]), np.array(bearings[k : k + 5]), np.zeros(5))
        for k in range(0, 300, 5)
    ]
    rows = [
        ("forward pass, compiled", lambda im: net.logits(im), images, 1),
        ("  baseline: numpy path, batch of one", lambda im: net.logits(im[None]), images, 1),
        ("decide() from 667 ranges, compiled", lambda sc: controller.decide(*sc), scenes, 1),
        ("  baseline: numpy image + network + rule", numpy_decide, scenes, 1),
        ("decide_many() of 5 scans, per scan", lambda b: controller.decide_many(*b), five, 5),
        ("image() from 667 ranges", lambda sc: controller.image(*sc), scenes, 1),
    ]
    for label, call, items, per_call in rows:
        wall, cpu = median_us(call, items, per_call)
        print(f"{label:42} {wall:7.1f} us wall ({cpu:6.1f} us CPU)")


if __name__ == "__main__":
    main()
