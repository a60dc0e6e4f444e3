"""Evaluation in lockstep against runs driven one by one (issue 13).

    python benchmarks/bench_lockstep.py MODEL_DIR [--seeds 5] [--worlds 1] [--decisions 9999]
        [--repeats 3]

Drives ``--seeds`` runs of ``--decisions`` decisions of a CNN controller on each of
``--worlds`` worlds (the default arena, then the protocol's unseen arenas) three ways,
in one process: one by one with :func:`selfnav.evaluation.rollout.drive` (the
baseline), one by one through :func:`~selfnav.evaluation.lockstep.drive_together` (a
run of 9,999 decisions alone: for a CNN on the numpy backend, one compiled loop), and
all together in one ``drive_together`` call (what an evaluation's seeds and worlds
do). Prints the median wall and CPU seconds per 9,999-decision run (CPU time shows
contention: wall well above CPU means a busy machine) and checks that every way gives
the same trajectories.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from selfnav import Simulator, World, load_controller
from selfnav.evaluation.lockstep import drive_together
from selfnav.evaluation.protocol import UNSEEN_WORLD_SEED
from selfnav.evaluation.rollout import drive


def timed(call) -> tuple[float, float, object]:
    """Wall and CPU seconds of one call, and what it returned."""
    wall, cpu = time.perf_counter(), time.process_time()
    out = call()
    return time.perf_counter() - wall, time.process_time() - cpu, out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("model", help="a model directory")
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--worlds", type=int, default=1)
    parser.add_argument("--decisions", type=int, default=9999)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    worlds = [World.generate(seed=0)]
    worlds += [World.generate(seed=UNSEEN_WORLD_SEED + k) for k in range(args.worlds - 1)]
    controller = load_controller(args.model)
    runs, n = args.seeds * len(worlds), args.decisions

    def sims() -> list[Simulator]:
        return [Simulator(w, seed=s) for w in worlds for s in range(args.seeds)]

    ways = {
        "drive(), one run at a time (baseline)": lambda: [drive(s, controller, n) for s in sims()],
        "drive_together, one run at a time": lambda: [
            drive_together([s], controller, n)[0] for s in sims()
        ],
        f"drive_together, {runs} runs at once": lambda: drive_together(sims(), controller, n),
    }
    drive_together(sims()[:1], controller, 10)  # compile and warm up before timing
    reference = None
    for label, call in ways.items():
        walls, cpus = [], []
        for _ in range(args.repeats):
            wall, cpu, out = timed(call)
            walls.append(wall / runs * 9999 / n)
            cpus.append(cpu / runs * 9999 / n)
        decisions = np.stack([t.decisions for t in out])  # type: ignore[attr-defined]
        if reference is None:
            reference = decisions
        same = "same runs" if np.array_equal(decisions, reference) else "RUNS DIFFER"
        print(
            f"{label:40} {statistics.median(walls):6.3f} s wall "
            f"({statistics.median(cpus):6.3f} s CPU) per 9,999-decision run  [{same}]"
        )


if __name__ == "__main__":
    main()
