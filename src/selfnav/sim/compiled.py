"""Compiled pieces both collectors share: one move, a random reset, the goal test.

They reuse the simulator's own kernels (:func:`selfnav.sim.collision.first_contact`
and friends, :func:`selfnav.sim.kinematics.advance_xyyaw`), so a move made here
ends exactly where :meth:`selfnav.sim.simulator.Simulator.step_many` puts it and
collides exactly when it does. :class:`Arena` lays a world, a robot and a goal
out as the flat arrays these kernels take.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray

from selfnav.frames import goal_direction
from selfnav.sim.actuation import move_arc
from selfnav.sim.collision import CIRCLE, clearance, rectangle_clearance
from selfnav.sim.kinematics import RobotConfig
from selfnav.sim.simulator import GOAL_MARGIN_M
from selfnav.sim.world import World

#: Attempts at a random reset before a start zone is declared too small for the robot.
RESET_ATTEMPTS = 1000


@dataclass(frozen=True)
class Arena:
    """A world, robot and goal as arrays for the compiled collectors.

    Attributes:
        polygons, centres, radii: the world's obstacles
            (see :class:`selfnav.sim.obstacles.Obstacles`).
        moves: (4, 2) ``[linear_m, angular_rad]`` by decision number (row 0 unused).
        bumper: ``[kind, radius_m, half_length_m, half_width_m]``.
        zones: (k, 3) start zones ``[x, y, r]`` in metres.
        bounds: ``[width_m, length_m]`` of the arena.
        goal: ``[east, north, limit_m]``: the goal axis and the projection on it past
            which the robot has reached the goal end (as the simulator decides it).
        period_s: how long one move lasts, seconds (latency is a fraction of it).
    """

    polygons: NDArray[np.float64]
    centres: NDArray[np.float64]
    radii: NDArray[np.float64]
    moves: NDArray[np.float64]
    bumper: NDArray[np.float64]
    zones: NDArray[np.float64]
    bounds: NDArray[np.float64]
    goal: NDArray[np.float64]
    period_s: float

    @classmethod
    def build(
        cls,
        world: World,
        robot: RobotConfig | None = None,
        goal_bearing_deg: float = 0.0,
        goal_margin_m: float = GOAL_MARGIN_M,
    ) -> Arena:
        """Lay out ``world`` for ``robot`` heading to ``goal_bearing_deg``."""
        if not math.isfinite(goal_bearing_deg):
            raise ValueError(f"goal_bearing_deg must be finite, got {goal_bearing_deg!r}")
        robot = robot or RobotConfig()
        o = world.obstacles
        gx, gy = goal_direction(goal_bearing_deg)
        corners = np.array(
            [[0, 0], [world.width, 0], [0, world.length], [world.width, world.length]]
        )
        # The same arithmetic as Simulator.__init__, so both agree on the goal to the bit.
        limit = float((corners @ np.array([gx, gy])).max()) - goal_margin_m
        zones = np.array([[z.x, z.y, z.r] for z in world.start_zones], dtype=np.float64)
        # Private writeable copies: kernels compiled for writeable arrays serve them all.
        return cls(
            np.array(o.polygons, dtype=np.float64, order="C"),
            np.array(o.centres, dtype=np.float64, order="C"),
            np.array(o.radii, dtype=np.float64, order="C"),
            np.array(robot.move_table(), dtype=np.float64, order="C"),
            np.array(robot.bumper_array(), dtype=np.float64, order="C"),
            zones.reshape(-1, 3),
            np.array([world.width, world.length], dtype=np.float64),
            np.array([gx, gy, limit], dtype=np.float64),
            robot.decision_period_s,
        )


@njit(cache=True)
def move(x, y, yaw, decision, moves, bumper, polygons, centres, radii):  # pragma: no cover
    """Drive one decision's arc as ``sweep_many`` does: ``(collided, x, y, yaw)`` after it."""
    hit, nx, ny, nyaw, _ = sweep(x, y, yaw, decision, moves, bumper, polygons, centres, radii)
    return hit, nx, ny, nyaw


@njit(cache=True)
def step_runs(
    runs, poses, decisions, moves, bumper, polygons, centres, radii, goals, column, records
):  # pragma: no cover - compiled
    """Each run ``r`` of ``runs`` drives ``decisions[r]`` from ``poses[r]`` as
    ``Simulator.step`` does, its end becoming ``poses[r]``.

    ``goals`` (runs, 3) is each run's ``Arena.goal``; ``records`` = (ends (runs, n, 3),
    collided, path lengths, reached goal (runs, n)) get the move at ``column``.
    """
    ends, hit, travelled, reached = records
    for r in runs:
        h, x, y, yaw, t = sweep(
            poses[r, 0], poses[r, 1], poses[r, 2], decisions[r], moves, bumper, polygons,
            centres, radii,
        )  # fmt: skip
        ends[r, column, 0], ends[r, column, 1], ends[r, column, 2] = x, y, yaw
        hit[r, column], travelled[r, column] = h, t
        reached[r, column] = at_goal(x, y, goals[r])
        poses[r, 0], poses[r, 1], poses[r, 2] = x, y, yaw


@njit(cache=True)
def sweep(x, y, yaw, decision, moves, bumper, polygons, centres, radii):  # pragma: no cover
    """:func:`move` and the arc length driven: ``(collided, x, y, yaw, travelled)``."""
    linear, angular = moves[decision, 0], moves[decision, 1]
    return move_arc(x, y, yaw, linear, angular, bumper, polygons, centres, radii)


@njit(cache=True)
def fits(x, y, yaw, bumper, bounds, polygons, centres, radii):  # pragma: no cover
    """Whether the bumper fits at a pose untouched (``Simulator.fits``)."""
    if bumper[0] == CIRCLE:
        if not (0.0 <= x <= bounds[0] and 0.0 <= y <= bounds[1]):
            return False
        return clearance(x, y, polygons, centres, radii) > bumper[1]
    gap = rectangle_clearance(x, y, yaw, bumper[2], bumper[3], polygons, centres, radii)
    return gap > 0.0


@njit(cache=True)
def random_reset(rng, zones, bumper, bounds, polygons, centres, radii):  # pragma: no cover
    """A random start zone, a uniform point in its disk and a uniform yaw in [-pi, pi).

    Returns ``(ok, x, y, yaw)``; ``ok`` is False when no attempt fitted.
    """
    for _ in range(RESET_ATTEMPTS):
        zone = min(int(rng.random() * zones.shape[0]), zones.shape[0] - 1)
        r = zones[zone, 2] * math.sqrt(rng.random())
        angle = -math.pi + 2.0 * math.pi * rng.random()
        yaw = -math.pi + 2.0 * math.pi * rng.random()
        x = zones[zone, 0] + r * math.cos(angle)
        y = zones[zone, 1] + r * math.sin(angle)
        if fits(x, y, yaw, bumper, bounds, polygons, centres, radii):
            return True, x, y, yaw
    return False, 0.0, 0.0, 0.0


@njit(cache=True)
def at_goal(x, y, goal):  # pragma: no cover - compiled
    """Whether a position has reached the goal end (``Simulator.at_goal``)."""
    return goal[0] * x + goal[1] * y >= goal[2]
