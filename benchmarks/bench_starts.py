"""Doomed starts: random start poses from which every sequence of moves collides.

The protocol resets the robot to a random point of a random start zone with a random
yaw. The robot can neither stop nor turn on the spot, so a pose facing a wall or a
desk corner too closely is *doomed*: no move has a collision-free continuation of
``S`` = 14 more moves (:class:`selfnav.sim.starts.StartCheck`), and any controller
collides within ``S + 1`` moves. Their share caps every controller's success
under the paper's random starts. With ``--model``, the model's own evaluation
(2 seeds x ``--decisions`` per world) is split into the episodes that began at a
doomed start and the others.

    .venv/bin/python benchmarks/bench_starts.py --kinds office corridors maze arena
    .venv/bin/python benchmarks/bench_starts.py --kinds office --model MODEL
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from selfnav.evaluation.protocol import UNSEEN_WORLD_SEED, evaluate
from selfnav.evaluation.rollout import Trajectory
from selfnav.sim import layouts
from selfnav.sim.simulator import Simulator
from selfnav.sim.starts import SAFETY_HORIZON, StartCheck


def doomed_share(check: StartCheck, sim: Simulator, starts: int) -> float:
    """Share of ``starts`` random resets of ``sim`` with no safe move."""
    poses = np.array([sim.reset().as_array() for _ in range(starts)])
    return float(check.doomed(poses).mean())


def episodes(trajectory: Trajectory, check: StartCheck) -> tuple[int, int, int]:
    """Episodes begun at a reset, how many began doomed, and how many of those collided."""
    t = trajectory
    ended = np.flatnonzero(t.collided | t.reached_goal)
    firsts = ended[ended < len(t.collided) - 1] + 1  # a last move's end starts nothing
    if len(firsts) == 0:
        return 0, 0, 0
    doomed = check.doomed(t.starts[firsts])
    finish = np.searchsorted(ended, firsts)  # the decision each such episode ends at
    collided = np.array([i < len(ended) and bool(t.collided[ended[i]]) for i in finish], dtype=bool)
    return len(firsts), int(doomed.sum()), int((doomed & collided).sum())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--kinds", nargs="+", choices=layouts.KINDS, default=["office"])
    parser.add_argument("--worlds", type=int, default=10)
    parser.add_argument("--starts", type=int, default=300, help="random resets per world")
    parser.add_argument("--model", help="also split this model's evaluation by its starts")
    parser.add_argument("--decisions", type=int, default=3000)
    args = parser.parse_args()
    for kind in args.kinds:
        shares, counts = [], np.zeros(5, dtype=int)
        for k in range(args.worlds):
            world = layouts.generate(kind, UNSEEN_WORLD_SEED + k)
            check = StartCheck(world)
            shares.append(doomed_share(check, Simulator(world, seed=0), args.starts))
            if args.model:
                e = evaluate(args.model, world=world, seeds=2, decisions=args.decisions)
                for run in e.runs:
                    m = run.metrics
                    counts += [*episodes(run.trajectory, check), m.goal_arrivals, m.collisions]
        row = {
            "kind": kind,
            "worlds": args.worlds,
            "starts_per_world": args.starts,
            "safety_horizon": SAFETY_HORIZON,
            "doomed_starts_percent": round(100 * float(np.mean(shares)), 2),
            "worst_world_percent": round(100 * max(shares), 2),
        }
        if args.model:
            reset, doomed, doomed_collided, arrivals, collisions = (int(c) for c in counts)
            fair = arrivals + collisions - doomed_collided
            row |= {
                "episodes_after_a_reset": reset,
                "doomed_episodes": doomed,
                "doomed_episodes_collided": doomed_collided,
                "arrivals": arrivals,
                "collisions": collisions,
                "success": round(100 * arrivals / max(1, arrivals + collisions), 1),
                "success_without_doomed_starts": round(100 * arrivals / max(1, fair), 1),
            }
        print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
