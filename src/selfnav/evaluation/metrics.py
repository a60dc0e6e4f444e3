"""The paper's figures of merit for one run (SPEC section 9), and their mean and spread.

* **direction**: displacement along the goal bearing summed over all
  decisions, divided by the path length driven. Each decision's displacement
  is its end minus its start, so the jump of a reset is never counted; the sign
  is kept, so a pure collision avoider that wanders scores near 0 and one that
  drives away from the goal scores below 0.
* **north time**: the share of decisions taken while the robot faced the goal
  (sector N of the compass bearing read before the decision).
* **collision avoidance**: ``G / (G + B)``, B the decisions that ended in a collision.

Also goal arrivals, resets and decisions per arrival, and the field's standard
figures beside the paper's (SPEC section 9), over **episodes** (the decisions
between two resets; an episode ends at the goal end or at a collision, and the
run's last, unfinished episode is not counted):

* **success**: arrivals / (arrivals + collisions), the share of traverses finished;
* **SPL** (Anderson et al. 2018): the mean over finished episodes of
  ``S * l / max(p, l)``, ``S`` 1 for an arrival, ``p`` the path driven in the
  episode and ``l`` the shortest collision-free path from its start to the goal
  end (:class:`selfnav.sim.shortest.ShortestPaths`); only with a planner given;
* **collisions per km** driven, and **decisions per collision**.

Beside direction, each world gets its **direction bound**
(:func:`direction_bound`): the direction of shortest collision-free traverses from
its start zones, about the most any controller that finishes them can score there
(well below 1 in a maze), so that direction / bound separates the world's share of
a low figure from the controller's.

With a goal point (``run.goal_point``) the goal bearing of each decision is the
bearing from its start to the point: direction is then the distance gained towards
the point over the path driven, north time the share of decisions facing the point,
and an episode's goal is the point's tolerance disc.

Per-decision collision avoidance hides crashes (99.3 % is one every ~150 moves),
so judge controllers by success first. Spreads over seeds are sample standard
deviations (``ddof=1``; 0 for a single seed); figures a run cannot have (success
with no finished episode) are ``None`` and left out of the mean.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from selfnav.evaluation.rollout import Trajectory
from selfnav.frames import (
    SECTOR_HALF_WIDTH_DEG,
    goal_direction,
    heading_offset_deg,
    yaw_to_bearing_deg,
)
from selfnav.sim.kinematics import RobotConfig
from selfnav.sim.shortest import ShortestPaths
from selfnav.sim.usability import zone_room
from selfnav.sim.world import World

#: The headline figures, in report order.
HEADLINE = ("direction", "north_time", "collision_avoidance")
#: The field's standard figures, reported beside the paper's.
STANDARD = ("success_rate", "spl", "collisions_per_km")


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
    episodes: int = 0
    success_rate: float | None = None
    spl: float | None = None
    collisions_per_km: float = 0.0
    decisions_per_collision: float | None = None

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def episode_bounds(run: Trajectory) -> list[tuple[int, int]]:
    """``(first, last)`` decision indices of each finished episode (last one ends it)."""
    ends = np.flatnonzero(run.resets)
    firsts = np.concatenate([[0], ends[:-1] + 1]) if len(ends) else np.empty(0, np.int64)
    return [(int(a), int(b)) for a, b in zip(firsts, ends, strict=True)]


def run_metrics(
    run: Trajectory,
    goal_bearing_deg: float = 0.0,
    shortest: Callable[[float, float], float] | None = None,
) -> RunMetrics:
    """The SPEC section 9 figures of one trajectory.

    Args:
        run: the trajectory.
        goal_bearing_deg: the goal bearing it was driven towards.
        shortest: the shortest path length (m) to the goal end from a point
            (``ShortestPaths.length``); without it SPL is ``None``.
    """
    n = len(run.decisions)
    if n == 0:
        raise ValueError("a run with no decisions has no metrics")
    if run.goal_point.size:
        point = run.goal_point[:2]
        before = np.hypot(*(point - run.starts[:, :2]).T)
        progress = float((before - np.hypot(*(point - run.ends[:, :2]).T)).sum())
        to_goal = point - run.starts[:, :2]
        goals_deg = yaw_to_bearing_deg(np.arctan2(to_goal[:, 1], to_goal[:, 0]))
        offsets = np.abs(heading_offset_deg(run.bearings_deg - goals_deg, 0.0))
    else:
        gx, gy = goal_direction(goal_bearing_deg)
        moved = run.ends[:, :2] - run.starts[:, :2]
        progress = float((moved @ np.array([gx, gy])).sum())
        offsets = np.abs(heading_offset_deg(run.bearings_deg, goal_bearing_deg))
    length = float(run.path_length_m.sum())
    collisions = int(run.collided.sum())
    arrivals = int(run.reached_goal.sum())
    episodes = episode_bounds(run)
    spl = None
    if shortest is not None and episodes:
        weights = []
        for a, b in episodes:
            if not run.reached_goal[b]:
                weights.append(0.0)
                continue
            best = shortest(float(run.starts[a, 0]), float(run.starts[a, 1]))
            driven = float(run.path_length_m[a : b + 1].sum())
            weights.append(best / max(driven, best) if math.isfinite(best) else 0.0)
        spl = float(np.mean(weights))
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
        episodes=len(episodes),
        success_rate=arrivals / len(episodes) if episodes else None,
        spl=spl,
        collisions_per_km=collisions / (length / 1000.0) if length > 0 else 0.0,
        decisions_per_collision=n / collisions if collisions else None,
    )


def direction_bound(
    paths: ShortestPaths, world: World, robot: RobotConfig, start: str = "random"
) -> float | None:
    """The world's direction bound for a run's starts: every start zone with equal odds
    (the paper's resets), or only the initial pose (``start="initial"``)."""
    zones = [zone_room(world, z, robot) for z in world.start_zones]
    if start == "initial":
        zones = [zones[0][:1]]
    return paths.direction_bound(zones)


def bound_figures(runs: list[tuple[float, float | None]]) -> dict[str, float | None]:
    """``direction_bound`` (mean over runs) and ``direction_of_bound`` (mean of each run's
    direction / its world's bound) of runs given as ``(direction, bound)``; runs with no
    bound are left out, ``None`` when none has one."""
    pairs = [(d, b) for d, b in runs if b is not None and b > 0]
    if not pairs:
        return {"direction_bound": None, "direction_of_bound": None}
    return {
        "direction_bound": float(np.mean([b for _, b in pairs])),
        "direction_of_bound": float(np.mean([d / b for d, b in pairs])),
    }


def mean_std(values: list[float | None]) -> dict[str, float | None]:
    """``{"mean", "std"}``, sample standard deviation (0 for one value); ``None``s skipped."""
    arr = np.asarray([v for v in values if v is not None], dtype=float)
    if arr.size == 0:
        return {"mean": None, "std": None}
    std = float(arr.std(ddof=1)) if arr.size > 1 else 0.0
    return {"mean": float(arr.mean()), "std": std}


def summarise(runs: list[RunMetrics]) -> dict[str, Any]:
    """Mean and std of the headline figures over runs, plus totals."""
    keys = HEADLINE + STANDARD
    out: dict[str, Any] = {k: mean_std([getattr(r, k) for r in runs]) for k in keys}
    arrivals = sum(r.goal_arrivals for r in runs)
    decisions = sum(r.decisions for r in runs)
    collisions = sum(r.collisions for r in runs)
    out.update(
        {
            "runs": len(runs),
            "total_decisions": decisions,
            "goal_arrivals": arrivals,
            "collisions": collisions,
            "resets": sum(r.resets for r in runs),
            "decisions_per_arrival": decisions / arrivals if arrivals else None,
            "decisions_per_collision": decisions / collisions if collisions else None,
            "episodes": sum(r.episodes for r in runs),
            "success_pooled": arrivals / (arrivals + collisions) if arrivals + collisions else None,
        }
    )
    return out
