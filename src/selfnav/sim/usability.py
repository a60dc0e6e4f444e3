"""Whether a world can be *used*, not only whether it is well-formed.

Why: a world file can pass every check of form (finite numbers, boxes inside the
arena, start zones clear of boxes) and still be useless: an arena narrower than the
bumper, or a start zone too small or too close to a wall for the robot to stand in,
or a goal end walled off. Commands then fail late with messages about poses the
user never gave. :func:`check_usable` says, before any work, which start zone fails
and why; ``selfnav world --check`` also reports :func:`goal_reachable`.

The checks are certain only in one direction: a zone reported without room has none
(for the rectangle bumper, not even for the disc inscribed in it), and a goal end
reported unreachable cannot be reached by any path of the bumper through free space.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np
from numpy.typing import NDArray

from selfnav.frames import goal_direction
from selfnav.sim.kinematics import RobotConfig
from selfnav.sim.shapes import StartZone, WorldError
from selfnav.sim.world import World

#: Rings and points per ring of the grid tried inside each start zone.
_RINGS, _PER_RING = 8, 24
#: Cell of the free-space grid the goal-reachability flood fill walks (m).
GRID_M = 0.1


def fit_radius(robot: RobotConfig) -> float:
    """Clearance a point needs for the bumper to fit there at some yaw (at least)."""
    if robot.bumper == "circle":
        return robot.bumper_radius_m
    return min(robot.bumper_length_m, robot.bumper_width_m) / 2.0


def zone_points(zone: StartZone) -> NDArray[np.float64]:
    """A fixed grid of points in a start zone's disk, its centre first."""
    points = [(zone.x, zone.y)]
    for ring in range(1, _RINGS + 1):
        radius = zone.r * ring / _RINGS
        for k in range(_PER_RING):
            angle = 2 * math.pi * k / _PER_RING
            points.append((zone.x + radius * math.cos(angle), zone.y + radius * math.sin(angle)))
    return np.array(points)


def _inside(world: World, points: NDArray[np.float64], margin: float) -> NDArray[np.bool_]:
    x, y = points[:, 0], points[:, 1]
    return (x > margin) & (x < world.width - margin) & (y > margin) & (y < world.length - margin)


def zone_room(world: World, zone: StartZone, robot: RobotConfig) -> NDArray[np.float64]:
    """The grid points of ``zone`` where the bumper fits (possibly none)."""
    points = zone_points(zone)
    need = fit_radius(robot)
    ok = _inside(world, points, need) & (world.clearance(points) > need)
    return points[ok]


def zone_problems(world: World, robot: RobotConfig | None = None) -> list[str]:
    """One line for each start zone where the robot's bumper cannot stand."""
    robot = robot or RobotConfig()
    need = fit_radius(robot)
    problems = []
    for i, zone in enumerate(world.start_zones):
        if len(zone_room(world, zone, robot)) == 0:
            why = (
                f"the arena is {world.width:g} m wide"
                if world.width <= 2 * need
                else "boxes or walls are closer than that everywhere in it"
            )
            problems.append(
                f"start_zones[{i}] at ({zone.x:g}, {zone.y:g}), r {zone.r:g} m: no room for "
                f"the robot's bumper ({need:g} m from anything; {why})"
            )
    return problems


def goal_point_problem(world: World, robot: RobotConfig | None = None) -> str | None:
    """Why the bumper cannot stand anywhere within the goal point's tolerance, or None
    (also None without a goal point)."""
    g = world.goal
    if g is None or len(zone_room(world, StartZone(g.x, g.y, g.r), robot or RobotConfig())):
        return None
    return (
        f"goal: no room for the robot's bumper within {g.r:g} m of the goal point "
        f"({g.x:g}, {g.y:g})"
    )


def check_usable(world: World, robot: RobotConfig | None = None, source: str = "world") -> None:
    """Raise :class:`WorldError` naming the first start zone with no room for the bumper."""
    problems = zone_problems(world, robot)
    if problems:
        more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
        raise WorldError(f"{source}: {problems[0]}{more}")


def goal_reachable(
    world: World,
    robot: RobotConfig | None = None,
    goal_bearing_deg: float = 0.0,
    goal_margin_m: float = 1.0,
) -> bool:
    """Whether the goal end (within ``goal_margin_m`` of the far wall along the goal
    bearing; the tolerance disc of the world's goal point if it has one) joins a start
    zone through free space the bumper fits in (a :data:`GRID_M` grid, 4-connected)."""
    robot = robot or RobotConfig()
    need = fit_radius(robot)
    nx, ny = max(1, int(world.width / GRID_M)), max(1, int(world.length / GRID_M))
    xs = (np.arange(nx) + 0.5) * world.width / nx
    ys = (np.arange(ny) + 0.5) * world.length / ny
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    points = np.column_stack([gx.ravel(), gy.ravel()])
    free = (_inside(world, points, need) & (world.clearance(points) > need)).reshape(nx, ny)
    if world.goal is not None:
        at_goal = np.hypot(gx - world.goal.x, gy - world.goal.y) <= world.goal.r
    else:
        ax, ay = goal_direction(goal_bearing_deg)
        w, h = world.width, world.length
        corners = np.array([[0, 0], [w, 0], [0, h], [w, h]])
        limit = float((corners @ np.array([ax, ay])).max()) - goal_margin_m
        at_goal = (gx * ax + gy * ay) >= limit
    seen = np.zeros_like(free)
    queue: deque[tuple[int, int]] = deque()
    for zone in world.start_zones:
        for x, y in zone_room(world, zone, robot):
            i = min(nx - 1, int(x / world.width * nx))
            j = min(ny - 1, int(y / world.length * ny))
            if free[i, j] and not seen[i, j]:
                seen[i, j] = True
                queue.append((i, j))
    while queue:
        i, j = queue.popleft()
        if at_goal[i, j]:
            return True
        for a, b in ((i + 1, j), (i - 1, j), (i, j + 1), (i, j - 1)):
            if 0 <= a < nx and 0 <= b < ny and free[a, b] and not seen[a, b]:
                seen[a, b] = True
                queue.append((a, b))
    return False
