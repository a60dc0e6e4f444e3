"""Shortest collision-free path lengths to the goal end, for SPL (Anderson et al. 2018).

SPL weighs each successful episode by ``l / max(p, l)``: ``p`` the path the robot
drove, ``l`` the shortest path a robot of the same bumper could have taken from
the episode's start to the goal end. We get ``l`` from one Dijkstra per world and
goal bearing: a grid of ``cell_m`` cells whose centres have clearance greater
than the bumper's radius (the world inflated by the bumper), 16-connected, with
every cell past the goal line as a source (with a goal point, every cell within
its tolerance). Looking up a start is then O(1).

What it guarantees: the distance field is the exact shortest 16-connected grid
path through free cell centres. A 16-connected metric overestimates straight
Euclidean distance by at most 2.7 %, and the discretisation moves a path by at
most about one cell (0.1 m by default) near obstacles, so ``l`` is within a few
per cent of the true shortest path of a point robot in the inflated world. It
ignores the robot's turning limits (20.4 degrees per move), so ``l`` is
optimistic for this robot: SPL reads low rather than high.

The same paths bound the paper's **direction** (SPEC section 9): a traverse from a
point must still gain :meth:`ShortestPaths.to_go` along the goal bearing and drives at
least ``l``, so no controller that finishes it scores above ``to_go / l`` there
(:meth:`ShortestPaths.direction_bound`). In a maze that is far below 1: the world,
not the controller, caps the figure.
"""

from __future__ import annotations

import heapq
import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from selfnav.frames import goal_direction
from selfnav.sim.collision import clearance_many
from selfnav.sim.shapes import Goal
from selfnav.sim.simulator import GOAL_MARGIN_M
from selfnav.sim.world import World

#: The 16-connected neighbourhood (knight moves included), as (dx, dy) cell steps.
_STEPS = np.array(
    [
        (1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1),
        (2, 1), (2, -1), (-2, 1), (-2, -1), (1, 2), (1, -2), (-1, 2), (-1, -2),
    ],
    dtype=np.int64,
)  # fmt: skip


@njit(cache=True)
def _dijkstra(free, source, steps, cell):  # pragma: no cover - compiled
    """Distances (m) from the source cells through free cells; inf where unreachable."""
    nx, ny = free.shape
    dist = np.full((nx, ny), np.inf)
    heap = [(0.0, 0, 0)]
    heap.pop()
    for i in range(nx):
        for j in range(ny):
            if source[i, j] and free[i, j]:
                dist[i, j] = 0.0
                heap.append((0.0, i, j))
    heapq.heapify(heap)
    while heap:
        d, i, j = heapq.heappop(heap)
        if d > dist[i, j]:
            continue
        for k in range(steps.shape[0]):
            di, dj = steps[k, 0], steps[k, 1]
            a, b = i + di, j + dj
            if a < 0 or b < 0 or a >= nx or b >= ny or not free[a, b]:
                continue
            if abs(di) == 2:
                # A knight move passes through the two cells half-way along it.
                h = i + di // 2
                if not (free[h, j] and free[h, b]):
                    continue
            elif abs(dj) == 2:
                h = j + dj // 2
                if not (free[i, h] and free[a, h]):
                    continue
            elif di != 0 and dj != 0 and not (free[a, j] and free[i, b]):
                continue
            nd = d + cell * math.sqrt(di * di + dj * dj)
            if nd < dist[a, b]:
                dist[a, b] = nd
                heapq.heappush(heap, (nd, a, b))
    return dist


class ShortestPaths:
    """Shortest path lengths from any free point to the goal end of one world.

    Args:
        world: the world.
        bumper_radius_m: radius the world is inflated by (a rectangle's circumscribed
            circle is a conservative choice).
        goal_bearing_deg: the goal bearing (the goal end is the far side along it).
        cell_m: grid resolution.
        goal: a goal point: paths then end within its tolerance, not at the goal end.
    """

    def __init__(
        self,
        world: World,
        bumper_radius_m: float = 0.30,
        goal_bearing_deg: float = 0.0,
        cell_m: float = 0.1,
        goal_margin_m: float = GOAL_MARGIN_M,
        goal: Goal | None = None,
    ) -> None:
        if not (math.isfinite(cell_m) and cell_m > 0):
            raise ValueError(f"cell_m must be > 0, got {cell_m!r}")
        self.cell_m = float(cell_m)
        nx = int(math.floor(world.width / cell_m)) + 1
        ny = int(math.floor(world.length / cell_m)) + 1
        xs, ys = np.arange(nx) * cell_m, np.arange(ny) * cell_m
        gx, gy = np.meshgrid(xs, ys, indexing="ij")
        points = np.column_stack([gx.ravel(), gy.ravel()])
        o = world.obstacles
        gap = clearance_many(points, o.polygons, o.centres, o.radii).reshape(nx, ny)
        self.free = gap > bumper_radius_m
        self.goal = goal
        ex, ey = goal_direction(goal_bearing_deg)
        w, h = world.width, world.length
        corners = np.array([[0, 0], [w, 0], [0, h], [w, h]])
        self._axis = (ex, ey)
        self._limit = float((corners @ np.array([ex, ey])).max()) - goal_margin_m
        if goal is not None:
            source = np.hypot(gx - goal.x, gy - goal.y) <= goal.r
        else:
            source = gx * ex + gy * ey >= self._limit
        self.distance = _dijkstra(self.free, source, _STEPS, self.cell_m)

    def length(self, x: float, y: float) -> float:
        """Shortest path length (m) from ``(x, y)`` to the goal end; ``inf`` if none.

        The nearest free cells within two cells are tried, each costing its
        distance plus the straight hop to it.
        """
        i0, j0 = round(x / self.cell_m), round(y / self.cell_m)
        nx, ny = self.distance.shape
        best = math.inf
        for i in range(max(i0 - 2, 0), min(i0 + 3, nx)):
            for j in range(max(j0 - 2, 0), min(j0 + 3, ny)):
                if self.free[i, j]:
                    hop = math.hypot(i * self.cell_m - x, j * self.cell_m - y)
                    best = min(best, float(self.distance[i, j]) + hop)
        return best

    def lengths(self, points: NDArray[np.float64]) -> NDArray[np.float64]:
        """:meth:`length` of each point (n, 2)."""
        return np.array([self.length(float(p[0]), float(p[1])) for p in np.asarray(points)])

    def to_go(self, x: float, y: float) -> float:
        """Displacement still to gain from ``(x, y)``: along the goal bearing to the goal
        end, or (with a goal point) towards the point until within its tolerance."""
        if self.goal is not None:
            return max(math.hypot(self.goal.x - x, self.goal.y - y) - self.goal.r, 0.0)
        return max(self._limit - (x * self._axis[0] + y * self._axis[1]), 0.0)

    def direction_bound(self, zones: list[NDArray[np.float64]]) -> float | None:
        """The best direction of traverses that start in ``zones`` (each an (n, 2) array
        of start points, drawn zone by zone with equal odds): mean gain over mean
        shortest length, each zone's points averaged; ``None`` if no point reaches the
        goal. Optimistic, like :meth:`length`, by the robot's turning limit."""
        gains, lengths = [], []
        for points in zones:
            pts = np.asarray(points, dtype=float).reshape(-1, 2)
            ls = self.lengths(pts)
            ok = np.isfinite(ls)
            if ok.any():
                gains.append(float(np.mean([self.to_go(*p) for p in pts[ok]])))
                lengths.append(float(ls[ok].mean()))
        total = sum(lengths)
        return sum(gains) / total if total > 0 else None
