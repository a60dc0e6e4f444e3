"""Obstacles as convex polygons: the one geometric form the lidar and bumper see.

Boxes and the arena's four walls are all stored as counter-clockwise quadrilaterals,
so the ray caster and the swept-collision test need a single code path. Walls are
slabs just outside the arena boundary, overlapping at the corners so no beam can
slip between them.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

#: Thickness of the wall slabs outside the arena boundary, metres.
WALL_THICKNESS_M = 0.2
#: Side of a cell of the obstacle grid index, metres.
GRID_CELL_M = 1.0


def box_polygons(boxes: NDArray[np.float64]) -> NDArray[np.float64]:
    """Corners of boxes ``[x, y, w, h, yaw]`` (n, 5) as CCW polygons (n, 4, 2)."""
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 5)
    half_w, half_h = boxes[:, 2:3] / 2.0, boxes[:, 3:4] / 2.0
    local_x = np.hstack([-half_w, half_w, half_w, -half_w])
    local_y = np.hstack([-half_h, -half_h, half_h, half_h])
    cos_yaw, sin_yaw = np.cos(boxes[:, 4:5]), np.sin(boxes[:, 4:5])
    world_x = boxes[:, 0:1] + cos_yaw * local_x - sin_yaw * local_y
    world_y = boxes[:, 1:2] + sin_yaw * local_x + cos_yaw * local_y
    return np.stack([world_x, world_y], axis=-1)


def wall_boxes(width_m: float, length_m: float, thickness_m: float = WALL_THICKNESS_M):
    """The four boundary walls as boxes ``[x, y, w, h, yaw]`` lying outside the arena."""
    t = thickness_m
    return np.array(
        [
            [width_m / 2, -t / 2, width_m + 2 * t, t, 0.0],  # south
            [width_m / 2, length_m + t / 2, width_m + 2 * t, t, 0.0],  # north
            [-t / 2, length_m / 2, t, length_m + 2 * t, 0.0],  # west
            [width_m + t / 2, length_m / 2, t, length_m + 2 * t, 0.0],  # east
        ],
        dtype=np.float64,
    )


@dataclass(frozen=True)
class Obstacles:
    """Everything solid in a world, laid out for the compiled kernels.

    Attributes:
        polygons: (n, 4, 2) CCW corners, boxes first, then the four walls.
        centres: (n, 2) centre of each polygon's bounding circle.
        radii: (n,) radius of each bounding circle, metres (used to cull).
        n_boxes: how many of the polygons are boxes rather than walls.
    """

    polygons: NDArray[np.float64]
    centres: NDArray[np.float64]
    radii: NDArray[np.float64]
    n_boxes: int

    @classmethod
    def from_boxes(cls, boxes: NDArray[np.float64], width_m: float, length_m: float) -> Obstacles:
        """Boxes ``[x, y, w, h, yaw]`` plus the walls of a ``width_m`` x ``length_m`` arena."""
        boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 5)
        every = np.vstack([boxes, wall_boxes(width_m, length_m)])
        polygons = np.ascontiguousarray(box_polygons(every))
        centres = np.ascontiguousarray(every[:, :2])
        radii = np.hypot(every[:, 2], every[:, 3]) / 2.0
        return cls(polygons, centres, np.ascontiguousarray(radii), len(boxes))

    @cached_property
    def grid(self) -> ObstacleGrid:
        """The uniform-grid index of these polygons (built on first use)."""
        return ObstacleGrid.build(self.polygons)


@dataclass(frozen=True)
class ObstacleGrid:
    """A uniform grid over the obstacles' bounding boxes: which polygons touch each cell.

    A query (a scan's range, a move's reach) visits only the cells its square
    covers, so its cost grows with the obstacles near the robot, not with all of a
    building's thousands. A polygon spanning several cells is listed in each; a
    query handles it once, in the first cell where its span and the query's meet
    (no marks, no allocation): the cell in the polygon's first column or the
    query's, and in its first row or the query's, which ``firsts`` tells beside
    each listing without a look-up of the polygon.

    Attributes:
        meta: ``[x0, y0, cell_m, columns, rows]``.
        start: (cells + 1,) offsets into ``items``, cell ``c = row * columns + column``.
        items: polygon indices, cell by cell.
        firsts: per entry of ``items``, bit 0: the cell is in its polygon's first
            column; bit 1: in its first row.
    """

    meta: NDArray[np.float64]
    start: NDArray[np.int64]
    items: NDArray[np.int64]
    firsts: NDArray[np.uint8]

    @classmethod
    def build(cls, polygons: NDArray[np.float64], cell_m: float = GRID_CELL_M) -> ObstacleGrid:
        lo, hi = polygons.min(axis=1), polygons.max(axis=1)  # (n, 2) each
        x0, y0 = float(lo[:, 0].min()), float(lo[:, 1].min())
        cols = int((hi[:, 0].max() - x0) // cell_m) + 1
        rows = int((hi[:, 1].max() - y0) // cell_m) + 1
        spans = np.empty((len(polygons), 4), dtype=np.int64)
        spans[:, 0] = np.clip((lo[:, 0] - x0) // cell_m, 0, cols - 1)
        spans[:, 1] = np.clip((lo[:, 1] - y0) // cell_m, 0, rows - 1)
        spans[:, 2] = np.clip((hi[:, 0] - x0) // cell_m, 0, cols - 1)
        spans[:, 3] = np.clip((hi[:, 1] - y0) // cell_m, 0, rows - 1)
        cells: list[list[tuple[int, int]]] = [[] for _ in range(rows * cols)]
        for k, (i0, j0, i1, j1) in enumerate(spans.tolist()):
            for j in range(j0, j1 + 1):
                for i in range(i0, i1 + 1):
                    cells[j * cols + i].append((k, (i == i0) | (j == j0) << 1))
        start = np.zeros(rows * cols + 1, dtype=np.int64)
        start[1:] = np.cumsum([len(c) for c in cells])
        count = int(start[-1])
        items = np.fromiter((k for c in cells for k, _ in c), dtype=np.int64, count=count)
        firsts = np.fromiter((f for c in cells for _, f in c), dtype=np.uint8, count=count)
        meta = np.array([x0, y0, cell_m, cols, rows], dtype=np.float64)
        return cls(meta, start, items, firsts)
