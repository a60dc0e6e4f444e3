"""Obstacles as convex polygons: the one geometric form the lidar and bumper see.

Boxes and the arena's four walls are all stored as counter-clockwise quadrilaterals,
so the ray caster and the swept-collision test need a single code path. Walls are
slabs just outside the arena boundary, overlapping at the corners so no beam can
slip between them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

#: Thickness of the wall slabs outside the arena boundary, metres.
WALL_THICKNESS_M = 0.2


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
