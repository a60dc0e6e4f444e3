"""The privileged expert: exhaustive look-ahead over the three moves with exact simulation.

It stands in for the paper's human operator (SPEC section 5) and is the upper
reference for every controller. It sees the world: from the true pose it
simulates every sequence of ``depth`` moves (``3 ** depth`` of them) with the
simulator's own swept-collision kernel, and scores each by

* survival first: a sequence that collides after ``s`` moves loses to any that
  survives longer; with ``escape`` on, a sequence must also leave at least one
  collision-free move at its end (a one-move-deeper dead-end check);
* then progress along the goal bearing (metres), plus a small reward for
  facing the goal at the end (``heading_weight``, per unit cosine) and for
  clearance along the way (``clearance_weight`` per metre of the smallest gap,
  capped at ``clearance_cap_m``).

A first move is worth its best sequence; ties go to STRAIGHT, then LEFT, then
RIGHT, so the expert is deterministic. The search is a compiled depth-first
walk that shares prefixes (``3 + 9 + ... + 3 ** depth`` moves) and checks only
the obstacles within reach of the whole tree.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray

from selfnav.decision import Decision
from selfnav.frames import Pose, goal_direction
from selfnav.sim.collision import CIRCLE, clearance, rectangle_clearance
from selfnav.sim.compiled import Arena, move
from selfnav.sim.kinematics import RobotConfig
from selfnav.sim.world import World

#: Survival outweighs any score: sequences are ranked by moves survived first.
_SURVIVAL = 1000.0


@dataclass(frozen=True)
class ExpertConfig:
    """How the expert searches and scores.

    Attributes:
        depth: moves looked ahead (the tree has ``3 ** depth`` leaves).
        heading_weight: reward per unit cosine between the final heading and the goal, metres.
        clearance_weight: reward per metre of the smallest bumper gap along a sequence.
        clearance_cap_m: gaps above this count as this much.
        escape: require a collision-free move after the last one (deeper dead-end check).
    """

    depth: int = 4
    heading_weight: float = 0.3
    clearance_weight: float = 0.5
    clearance_cap_m: float = 0.3
    escape: bool = True

    def __post_init__(self) -> None:
        if isinstance(self.depth, bool) or not isinstance(self.depth, (int, np.integer)):
            raise ValueError(f"ExpertConfig.depth must be an integer, got {self.depth!r}")
        if not 1 <= self.depth <= 10:
            raise ValueError(f"ExpertConfig.depth must be in 1..10, got {self.depth}")
        for name in ("heading_weight", "clearance_weight", "clearance_cap_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"ExpertConfig.{name} must be finite and >= 0, got {value!r}")


@njit(cache=True)
def _gap(x, y, yaw, bumper, polygons, centres, radii):  # pragma: no cover - compiled
    if bumper[0] == CIRCLE:
        return clearance(x, y, polygons, centres, radii) - bumper[1]
    return rectangle_clearance(x, y, yaw, bumper[2], bumper[3], polygons, centres, radii)


@njit(cache=True)
def plan(
    x,
    y,
    yaw,
    depth,
    moves,
    bumper,
    polygons,
    centres,
    radii,
    goal,
    heading_weight,
    clearance_weight,
    clearance_cap,
    escape,
    values,
):  # pragma: no cover - compiled
    """Fill ``values[1..3]`` with each first move's best sequence value; return the best move."""
    # Only obstacles within reach of the whole tree matter; the kernels take the min
    # over obstacles, so dropping the others changes no result.
    longest = max(moves[1, 0], max(moves[2, 0], moves[3, 0]))
    extent = bumper[1] if bumper[0] == CIRCLE else math.hypot(bumper[2], bumper[3])
    reach = (depth + 1) * longest + extent + clearance_cap + 0.1
    keep = np.empty(polygons.shape[0], dtype=np.bool_)
    for k in range(polygons.shape[0]):
        keep[k] = math.hypot(centres[k, 0] - x, centres[k, 1] - y) - radii[k] <= reach
    P = polygons[keep]
    C = centres[keep]
    R = radii[keep]
    gx, gy = goal[0], goal[1]
    total = depth + (1 if escape else 0)
    px = np.empty(depth + 1)
    py = np.empty(depth + 1)
    pyaw = np.empty(depth + 1)
    gap = np.empty(depth + 1)
    option = np.zeros(depth + 1, dtype=np.int64)
    px[0], py[0], pyaw[0] = x, y, yaw
    gap[0] = min(_gap(x, y, yaw, bumper, P, C, R), clearance_cap)
    for d in range(4):
        values[d] = -math.inf
    level = 0
    first = 0
    while level >= 0:
        option[level] += 1
        if option[level] > 3:
            option[level] = 0
            level -= 1
            continue
        o = option[level]
        if level == 0:
            first = o
        hit, nx, ny, nyaw = move(px[level], py[level], pyaw[level], o, moves, bumper, P, C, R)
        if hit:
            value = _SURVIVAL * (level - total) + (px[level] - x) * gx + (py[level] - y) * gy
            values[first] = max(values[first], value)
            continue
        g = min(gap[level], min(_gap(nx, ny, nyaw, bumper, P, C, R), clearance_cap))
        if level + 1 < depth:
            level += 1
            px[level], py[level], pyaw[level], gap[level] = nx, ny, nyaw, g
            option[level] = 0
            continue
        score = (
            (nx - x) * gx
            + (ny - y) * gy
            + heading_weight * (math.cos(nyaw) * gx + math.sin(nyaw) * gy)
            + clearance_weight * g
        )
        survived = depth
        if escape:
            for e in range(1, 4):
                if not move(nx, ny, nyaw, e, moves, bumper, P, C, R)[0]:
                    survived += 1
                    break
        values[first] = max(values[first], _SURVIVAL * (survived - total) + score)
    best = 1
    for d in range(2, 4):
        if values[d] > values[best]:
            best = d
    return best


class Expert:
    """The privileged planner for one world, robot and goal bearing.

    Args:
        world: the world it sees (its obstacles, exactly).
        robot: the robot's moves and bumper (the paper's by default).
        depth: moves looked ahead.
        goal_bearing_deg: compass bearing of the goal, degrees clockwise from north.
        config: search and scoring options; ``depth`` overrides its depth.
    """

    def __init__(
        self,
        world: World,
        robot: RobotConfig | None = None,
        depth: int = 4,
        goal_bearing_deg: float = 0.0,
        config: ExpertConfig | None = None,
    ) -> None:
        base = config or ExpertConfig()
        self.config = ExpertConfig(
            depth, base.heading_weight, base.clearance_weight, base.clearance_cap_m, base.escape
        )
        self.world = world
        self.robot = robot or RobotConfig()
        self.goal_bearing_deg = float(goal_bearing_deg)
        self.arena = Arena.build(world, self.robot, self.goal_bearing_deg)
        self._scratch = np.empty(4)

    @property
    def depth(self) -> int:
        """Moves looked ahead."""
        return self.config.depth

    def values(self, pose: Pose) -> NDArray[np.float64]:
        """Value of each first move, (3,) for STRAIGHT, LEFT, RIGHT; higher is better."""
        out = np.empty(4)
        self._plan(pose.x, pose.y, pose.yaw, out)
        return out[1:].copy()

    def choose(
        self,
        pose: Pose,
        goal_bearing_deg: float | None = None,
        also: tuple[NDArray, NDArray, NDArray] | None = None,
    ) -> Decision:
        """The best move from ``pose``, towards ``goal_bearing_deg`` if given (a goal
        point's bearing from ``pose``) instead of the planner's own goal bearing, and
        around ``also`` (polygons, centres, radii: movers where they are now) too."""
        goal = self.arena.goal
        if goal_bearing_deg is not None:
            goal = np.array([*goal_direction(goal_bearing_deg), 0.0])
        return Decision(self._plan(pose.x, pose.y, pose.yaw, np.empty(4), goal, also))

    def choose_xyyaw(self, x: float, y: float, yaw: float) -> int:
        """The best move's number (1..3) from a pose given as numbers (no Pose built)."""
        return self._plan(x, y, yaw, self._scratch)

    def _plan(
        self,
        x: float,
        y: float,
        yaw: float,
        out: NDArray[np.float64],
        goal: NDArray[np.float64] | None = None,
        also: tuple[NDArray, NDArray, NDArray] | None = None,
    ) -> int:
        a, c = self.arena, self.config
        polygons, centres, radii = a.polygons, a.centres, a.radii
        if also is not None:
            polygons = np.concatenate([polygons, also[0]])
            centres = np.concatenate([centres, also[1]])
            radii = np.concatenate([radii, also[2]])
        return int(
            plan(
                float(x),
                float(y),
                float(yaw),
                c.depth,
                a.moves,
                a.bumper,
                polygons,
                centres,
                radii,
                a.goal if goal is None else goal,
                c.heading_weight,
                c.clearance_weight,
                c.clearance_cap_m,
                c.escape,
                out,
            )
        )


class ExpertController:
    """The expert behind the common controller call; it reads ``sim.pose`` (privileged).

    The scan and bearing it is given are ignored: it plans from the true pose in
    the simulator's world, towards the goal bearing of each call (with a goal point,
    a bearing that changes every move: one planner serves them all). Movers it sees
    where they are at each decision, as if they stood still there (discs as the
    squares around them): it does not predict their motion, so it can still be hit.
    """

    def __init__(self, sim, depth: int = 4, config: ExpertConfig | None = None) -> None:
        self.sim = sim
        self.depth = depth
        self.config = config
        self._experts: dict[float, Expert] = {}

    def expert(self, goal_bearing_deg: float = 0.0) -> Expert:
        """The planner for one goal bearing (built once, then reused)."""
        key = float(goal_bearing_deg)
        if key not in self._experts:
            self._experts[key] = Expert(
                self.sim.world, self.sim.robot, self.depth, key, config=self.config
            )
        return self._experts[key]

    def decide(
        self, ranges: NDArray[np.float64], bearing_deg: float, goal_bearing_deg: float = 0.0
    ) -> Decision:
        movers = self.sim.movers
        also = movers.footprints() if movers is not None else None
        if self.sim.goal_point is not None:
            return self.expert().choose(self.sim.pose, goal_bearing_deg, also)
        return self.expert(goal_bearing_deg).choose(self.sim.pose, also=also)
