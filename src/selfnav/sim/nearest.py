"""Clearance of many points through the obstacle grid index: the same distances, sooner.

:meth:`selfnav.sim.world.World.clearance` measures every point against every
polygon (each culled by its bounding circle); for the compass disturbance at every
record of a collection that is most of the realism's compass cost. Here only the
polygons of the grid cells within a reach of the point are measured, the reach
doubling until the nearest one lies inside it (or every polygon is a candidate).
Any polygon nearer than that lies in those cells, so the distance is the minimum
over the same polygon distances: the very number ``World.clearance`` gives.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from selfnav.sim.geometry import point_polygon_distance
from selfnav.sim.lidar import grid_candidates
from selfnav.sim.obstacles import Obstacles

#: The first reach searched around a point, metres (a robot's clearance is about this).
FIRST_REACH_M = 1.0


@njit(cache=True)
def _grid_clearance(
    points, polygons, centres, radii, meta, start, items, firsts, first_reach
):  # pragma: no cover - compiled
    out = np.empty(points.shape[0])
    for i in range(points.shape[0]):
        px, py = points[i, 0], points[i, 1]
        reach = first_reach
        while True:
            cand = grid_candidates(
                px, py, 0.0, 0.0, reach, centres, radii, meta, start, items, firsts
            )
            best = math.inf
            for k in cand:
                best = min(best, point_polygon_distance(px, py, polygons[k]))
            # A polygon nearer than best (< reach) has its nearest point, so a cell,
            # within the query square: it was a candidate.
            if best < reach - 1e-9 or cand.shape[0] == polygons.shape[0]:
                break
            reach *= 2.0
        out[i] = best
    return out


def grid_clearance(obstacles: Obstacles, points: NDArray[np.float64]) -> NDArray[np.float64]:
    """Distance (m) from each point (n, 2) to the nearest polygon; 0 inside one."""
    points = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
    if len(obstacles.polygons) == 0:
        return np.full(len(points), math.inf)
    g = obstacles.grid
    return _grid_clearance(
        points,
        obstacles.polygons,
        obstacles.centres,
        obstacles.radii,
        g.meta,
        g.start,
        g.items,
        g.firsts,
        FIRST_REACH_M,
    )
