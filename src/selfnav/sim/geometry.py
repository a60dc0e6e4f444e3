"""Compiled point-to-segment and point-to-polygon distances: the geometry the world
checks, the generator, the lidar's culling and the collision kernels all measure with."""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True)
def point_segment_distance(px, py, ax, ay, bx, by):  # pragma: no cover - compiled
    """Distance from a point to the segment from (ax, ay) to (bx, by)."""
    ex, ey = bx - ax, by - ay
    length2 = ex * ex + ey * ey
    t = 0.0
    if length2 > 0.0:
        t = ((px - ax) * ex + (py - ay) * ey) / length2
        t = min(1.0, max(0.0, t))
    return math.hypot(ax + t * ex - px, ay + t * ey - py)


@njit(cache=True)
def point_polygon_distance(px, py, poly):  # pragma: no cover - compiled
    """Distance from a point to a CCW convex polygon; 0 inside it."""
    inside = True
    best = math.inf
    for e in range(poly.shape[0]):
        ax, ay = poly[e, 0], poly[e, 1]
        bx, by = poly[(e + 1) % poly.shape[0], 0], poly[(e + 1) % poly.shape[0], 1]
        if (bx - ax) * (py - ay) - (by - ay) * (px - ax) < 0.0:
            inside = False
        best = min(best, point_segment_distance(px, py, ax, ay, bx, by))
    return 0.0 if inside else best
