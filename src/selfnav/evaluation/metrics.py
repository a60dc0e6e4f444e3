"""The paper's figures of merit for one run (SPEC section 9), and their mean and spread.

* **direction**: displacement along the goal bearing summed over all
  decisions, divided by the path length driven. Each decision's displacement
  is its end minus its start, so the jump of a reset is never counted; the sign
  is kept, so a pure collision avoider that wanders scores near 0 and one that
  drives away from the goal scores below 0.
* **north time**: the share of decisions taken while the robot faced the goal
  (sector N of the compass bearing read before the decision).
* **collision avoidance**: ``G / (G + B)``, B the decisions that ended in a collision.

Also goal arrivals, resets and decisions per arrival. Spreads over seeds are
sample standard deviations (``ddof=1``; 0 for a single seed).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from selfnav.evaluation.rollout import Trajectory
from selfnav.frames import SECTOR_HALF_WIDTH_DEG, goal_direction, heading_offset_deg

#: The headline figures, in report order.
HEADLINE = ("direction", "north_time", "collision_avoidance")


@dataclass(frozen=True)
class RunMetrics:
    """Figures of one run; fractions are 0..1 (direction is -1..1)."""

    decisions: int
    direction: float
    north_time: float
    collision_avoidance: float
    collisions: int
    goal_arrivals: int
    resets: int
    decisions_per_arrival: float | None
    path_length_m: float
    goal_progress_m: float

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def run_metrics(run: Trajectory, goal_bearing_deg: float = 0.0) -> RunMetrics:
    """The SPEC section 9 figures of one trajectory."""
    n = len(run.decisions)
    if n == 0:
        raise ValueError("a run with no decisions has no metrics")
    gx, gy = goal_direction(goal_bearing_deg)
    moved = run.ends[:, :2] - run.starts[:, :2]
    progress = float((moved @ np.array([gx, gy])).sum())
    length = float(run.path_length_m.sum())
    offsets = np.abs(heading_offset_deg(run.bearings_deg, goal_bearing_deg))
    collisions = int(run.collided.sum())
    arrivals = int(run.reached_goal.sum())
    return RunMetrics(
        decisions=n,
        direction=progress / length if length > 0 else 0.0,
        north_time=float((offsets <= SECTOR_HALF_WIDTH_DEG).mean()),
        collision_avoidance=1.0 - collisions / n,
        collisions=collisions,
        goal_arrivals=arrivals,
        resets=int(run.resets.sum()),
        decisions_per_arrival=n / arrivals if arrivals else None,
        path_length_m=length,
        goal_progress_m=progress,
    )


def mean_std(values: list[float]) -> dict[str, float]:
    """``{"mean", "std"}`` with the sample standard deviation (0 for one value)."""
    arr = np.asarray(values, dtype=float)
    if arr.size == 0:
        return {"mean": math.nan, "std": math.nan}
    std = float(arr.std(ddof=1)) if arr.size > 1 else 0.0
    return {"mean": float(arr.mean()), "std": std}


def summarise(runs: list[RunMetrics]) -> dict[str, Any]:
    """Mean and std of the headline figures over runs, plus totals."""
    out: dict[str, Any] = {k: mean_std([getattr(r, k) for r in runs]) for k in HEADLINE}
    arrivals = sum(r.goal_arrivals for r in runs)
    decisions = sum(r.decisions for r in runs)
    out.update(
        {
            "runs": len(runs),
            "total_decisions": decisions,
            "goal_arrivals": arrivals,
            "collisions": sum(r.collisions for r in runs),
            "resets": sum(r.resets for r in runs),
            "decisions_per_arrival": decisions / arrivals if arrivals else None,
        }
    )
    return out
