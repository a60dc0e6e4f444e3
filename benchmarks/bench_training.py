"""Training a sweep (issue 13): each network alone against all of them in one group.

Trains ``--networks`` paper-profile networks (60,000 2x67 images, batch 128,
one torch thread) on sets of real scans, first one by one with
:func:`selfnav.model.training.train` by the ``autograd`` engine (the baseline,
main's path, in the same process), then one by one by the ``handwritten`` engine,
then together with :func:`selfnav.model.training.train_group` (handwritten) in
groups of each ``--group`` size, alternating per repeat so that load changes hit
all. Prints the median CPU and wall seconds per network and epoch, the CPU
seconds of a 20-epoch paper network alone and amortised in each group size
against issue 13's 15 s, whether the batched weights equal the alone ones bit
for bit (they must: see :func:`selfnav.model.training.train_group`), and
how far the two engines' validation accuracies lie apart.

Run::

    python benchmarks/bench_training.py [--networks 6] [--group 6 3] [--epochs 2] [--repeats 3]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np
from bench_train_eval import realistic_set

from selfnav import World
from selfnav.model import ModelSpec
from selfnav.model.training import profile, train, train_group

PAPER_EPOCHS = 20
#: The engine timed alone and batched; the baseline is always ``autograd`` alone.
ENGINE = "handwritten"


def timed(fn) -> tuple[float, float, object]:
    wall, cpu = time.perf_counter(), time.process_time()
    out = fn()
    return time.process_time() - cpu, time.perf_counter() - wall, out


#: Issue 13's must-hold: a paper network in this many CPU seconds of one core.
TARGET_S = 15.0


def _verdict(seconds: float) -> str:
    return f"  (target <= {TARGET_S:g} s: {'met' if seconds <= TARGET_S else 'not met'})"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--networks", type=int, default=6, help="networks in the sweep")
    parser.add_argument("--group", type=int, nargs="+", default=[6], help="group sizes to time")
    parser.add_argument("--images", type=int, default=60_000)
    parser.add_argument("--epochs", type=int, default=2, help="per network (paper: 20)")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    print(f"load average before: {' '.join(f'{x:.1f}' for x in os.getloadavg())}")

    import torch  # noqa: F401  (imported before timing, as a warm process has it)

    world = World.generate(seed=0)
    sets = [realistic_set(world, args.images, rows=2, seed=s) for s in range(args.networks)]
    spec = ModelSpec(rows=2)
    configs = [profile("paper", epochs=args.epochs, seed=s) for s in range(args.networks)]
    times: dict[str, list[tuple[float, float]]] = {"autograd alone": [], "alone": []}
    times.update({f"group of {g}": [] for g in args.group})
    identical = True
    pairs = list(zip(sets, configs, strict=True))
    for _ in range(args.repeats):
        cpu, wall, autograd = timed(
            lambda: [train(d, spec, c, engine="autograd") for d, c in pairs]
        )
        times["autograd alone"].append((cpu, wall))
        cpu, wall, alone = timed(lambda: [train(d, spec, c, engine=ENGINE) for d, c in pairs])
        times["alone"].append((cpu, wall))
        for g in args.group:

            def sweep(g=g):
                out = []
                for i in range(0, args.networks, g):
                    out += train_group(sets[i : i + g], spec, configs[i : i + g], engine=ENGINE)
                return out

            cpu, wall, grouped = timed(sweep)
            times[f"group of {g}"].append((cpu, wall))
            identical &= all(
                np.array_equal(a.tensors[k], b.tensors[k])
                for a, b in zip(alone, grouped, strict=True)
                for k in a.tensors
            )
    units = args.networks * args.epochs
    print(
        f"{args.networks} networks x {args.images} images x {args.epochs} epochs, "
        f"medians of {args.repeats}; per network and epoch, and x{PAPER_EPOCHS} epochs:"
    )
    base = statistics.median(c for c, _ in times["autograd alone"])
    for name, runs in times.items():
        cpu = statistics.median(c for c, _ in runs) / units
        wall = statistics.median(w for _, w in runs) / units
        print(
            f"  {name:<15} {cpu:6.2f} s CPU {wall:6.2f} s wall per epoch; "
            f"paper network {PAPER_EPOCHS * cpu:6.1f} s CPU ({PAPER_EPOCHS * wall:6.1f} s wall)"
            f"  x{base / units / cpu:4.2f}"
        )
    alone_s = PAPER_EPOCHS * statistics.median(c for c, _ in times["alone"]) / units
    batched = {
        g: PAPER_EPOCHS * statistics.median(c for c, _ in times[f"group of {g}"]) / units
        for g in args.group
    }
    print(f"a paper network ({PAPER_EPOCHS} epochs), CPU s of one core, by the {ENGINE} engine:")
    print(f"  alone                       {alone_s:6.1f} s{_verdict(alone_s)}")
    for g, cpu in batched.items():
        print(f"  amortised in groups of {g:<4} {cpu:6.1f} s{_verdict(cpu)}")
    print(f"batched weights bit-identical to alone: {identical}")
    gaps = [
        abs(a.summary["final_val_accuracy"] - b.summary["final_val_accuracy"])
        for a, b in zip(alone, autograd, strict=True)
    ]
    print(f"validation accuracy, handwritten against autograd: at most {max(gaps):.4f} apart")
    print(f"load average after: {' '.join(f'{x:.1f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
