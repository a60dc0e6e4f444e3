"""What moving obstacles cost the simulator: decisions per second (scan + step) with 0,
4 and 10 people in the paper's arena, the static world as the baseline in the same
process, medians over repeats.

    .venv/bin/python benchmarks/bench_movers.py [--repeats 5] [--decisions 300]
"""

from __future__ import annotations

import argparse
import statistics
import time

from selfnav import World
from selfnav.sim.movers import scatter
from selfnav.sim.simulator import Simulator


def rate(world: World, decisions: int) -> float:
    """Decisions per second of a scan-and-step loop, reset at every contact."""
    sim = Simulator(world, seed=0)
    started = time.perf_counter()
    for _ in range(decisions):
        sim.scan()
        if sim.step("STRAIGHT").collided:
            sim.reset()
    return decisions / (time.perf_counter() - started)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--decisions", type=int, default=300)
    args = parser.parse_args()
    base = World.generate(seed=0)
    worlds = {n: scatter(base, n, seed=0) if n else base for n in (0, 4, 10)}
    for world in worlds.values():  # compile every kernel first
        rate(world, 20)
    medians = {}
    for n, world in worlds.items():
        medians[n] = statistics.median(rate(world, args.decisions) for _ in range(args.repeats))
    for n, value in medians.items():
        print(f"{n:2d} movers: {value:8.0f} decisions/s ({value / medians[0]:.2f} x static)")


if __name__ == "__main__":
    main()
