"""Bumper contact: clearance from obstacles and exact swept collision along a move.

A collision is any contact along the whole motion, not only at its end. For the
circular bumper the test is exact: the robot centre's path (a line or an arc)
is intersected with the obstacle grown by the bumper radius, whose boundary is
four offset edges and four corner circles; the first crossing is the contact.

The rectangular bumper turns as it moves, so its swept shape has no simple closed
form; it is checked at poses close enough that no point of the bumper moves more
than ``RECT_STEP_M`` between two of them, and a pose counts as touching within
half that distance. The test is conservative: it never misses a contact, and
stops the robot at the last checked pose before it, at most
``1.5 * RECT_STEP_M`` short of the true contact.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from selfnav.sim.geometry import point_polygon_distance, point_segment_distance
from selfnav.sim.kinematics import advance_xyyaw

_TOL = 1e-12
_INF = math.inf

#: Largest motion of any rectangle-bumper point between two checked poses, metres.
RECT_STEP_M = 0.004

#: Bumper kinds, as the kernels number them.
CIRCLE, RECTANGLE = 0, 1


@njit(cache=True)
def clearance(px, py, polygons, centres, radii):  # pragma: no cover - compiled
    """Distance from a point to the nearest obstacle (0 when inside one)."""
    best = _INF
    for k in range(polygons.shape[0]):
        if math.hypot(centres[k, 0] - px, centres[k, 1] - py) - radii[k] >= best:
            continue
        best = min(best, point_polygon_distance(px, py, polygons[k]))
    return best


@njit(cache=True)
def clearance_many(points, polygons, centres, radii):  # pragma: no cover - compiled
    """:func:`clearance` for each row of a (n, 2) array of points."""
    out = np.empty(points.shape[0])
    for i in range(points.shape[0]):
        out[i] = clearance(points[i, 0], points[i, 1], polygons, centres, radii)
    return out


@njit(cache=True)
def _line_segment_hit(x, y, c, s, length, ax, ay, bx, by):  # pragma: no cover - compiled
    fx, fy = bx - ax, by - ay
    denom = c * fy - s * fx
    if abs(denom) < 1e-15:
        return _INF
    wx, wy = ax - x, ay - y
    t = (wx * fy - wy * fx) / denom
    u = (wx * s - wy * c) / denom
    if -_TOL <= u <= 1.0 + _TOL and -_TOL <= t <= length:
        return max(t, 0.0)
    return _INF


@njit(cache=True)
def _line_circle_hit(x, y, c, s, length, vx, vy, r):  # pragma: no cover - compiled
    wx, wy = x - vx, y - vy
    b = wx * c + wy * s
    disc = b * b - (wx * wx + wy * wy - r * r)
    if disc < -_TOL:
        return _INF
    t = -b - math.sqrt(max(disc, 0.0))
    if -_TOL <= t <= length:
        return max(t, 0.0)
    return _INF


@njit(cache=True)
def _arc_length_to(cx, cy, rho, phi0, ccw, px, py):  # pragma: no cover - compiled
    """Arc length from the start (angle phi0 about the turn centre) to point p."""
    phi = math.atan2(py - cy, px - cx)
    d = phi - phi0 if ccw else phi0 - phi
    return (d % (2.0 * math.pi)) * rho


@njit(cache=True)
def _arc_segment_hit(cx, cy, rho, phi0, ccw, length, ax, ay, bx, by):  # pragma: no cover
    fx, fy = bx - ax, by - ay
    gx, gy = ax - cx, ay - cy
    a = fx * fx + fy * fy
    b = 2.0 * (gx * fx + gy * fy)
    cc = gx * gx + gy * gy - rho * rho
    disc = b * b - 4.0 * a * cc
    if disc < -_TOL * max(1.0, b * b) or a == 0.0:
        return _INF
    root = math.sqrt(max(disc, 0.0))
    best = _INF
    for u in ((-b - root) / (2.0 * a), (-b + root) / (2.0 * a)):
        if -_TOL <= u <= 1.0 + _TOL:
            s = _arc_length_to(cx, cy, rho, phi0, ccw, ax + u * fx, ay + u * fy)
            if s <= length:
                best = min(best, s)
    return best


@njit(cache=True)
def _arc_circle_hit(cx, cy, rho, phi0, ccw, length, vx, vy, r):  # pragma: no cover
    dx, dy = vx - cx, vy - cy
    d = math.hypot(dx, dy)
    if d == 0.0 or d > rho + r + 1e-9 or d < abs(rho - r) - 1e-9:
        return _INF
    a = (rho * rho - r * r + d * d) / (2.0 * d)
    h = math.sqrt(max(rho * rho - a * a, 0.0))
    ux, uy = dx / d, dy / d
    bx, by = cx + a * ux, cy + a * uy
    s1 = _arc_length_to(cx, cy, rho, phi0, ccw, bx - h * uy, by + h * ux)
    s2 = _arc_length_to(cx, cy, rho, phi0, ccw, bx + h * uy, by - h * ux)
    best = min(s1, s2)
    return best if best <= length else _INF


@njit(cache=True)
def first_contact(
    x, y, yaw, linear_m, angular_rad, radius, polygons, centres, radii
):  # pragma: no cover - compiled
    """Arc length (m) at which a circular bumper first touches an obstacle; inf if never.

    0 means the bumper already touches at the start.
    """
    if clearance(x, y, polygons, centres, radii) <= radius:
        return 0.0
    return path_contact(x, y, yaw, linear_m, angular_rad, radius, polygons, centres, radii)


@njit(cache=True)
def path_contact(
    x, y, yaw, linear_m, angular_rad, radius, polygons, centres, radii
):  # pragma: no cover - compiled
    """:func:`first_contact` for a bumper known to start clear: the start's clearance
    is not computed again (a latency move's second arc starts where the first ended)."""
    if linear_m <= 0.0:  # turning on the spot sweeps nothing with a centred circle
        return _INF
    c, s = math.cos(yaw), math.sin(yaw)
    straight = abs(angular_rad) < 1e-12
    cx = cy = rho = phi0 = 0.0
    ccw = angular_rad > 0.0
    if not straight:
        turn_radius = linear_m / angular_rad
        cx, cy = x - turn_radius * s, y + turn_radius * c
        rho = abs(turn_radius)
        phi0 = math.atan2(y - cy, x - cx)
    mx, my, _ = advance_xyyaw(x, y, yaw, linear_m, angular_rad, 0.5)
    reach = 0.5 * linear_m + radius + 1e-9
    best = _INF
    for k in range(polygons.shape[0]):
        if math.hypot(centres[k, 0] - mx, centres[k, 1] - my) - radii[k] > reach:
            continue
        poly = polygons[k]
        for e in range(4):
            ax, ay = poly[e, 0], poly[e, 1]
            bx, by = poly[(e + 1) % 4, 0], poly[(e + 1) % 4, 1]
            ex, ey = bx - ax, by - ay
            norm = math.hypot(ex, ey)
            nx, ny = radius * ey / norm, -radius * ex / norm
            if straight:
                hit = _line_segment_hit(x, y, c, s, linear_m, ax + nx, ay + ny, bx + nx, by + ny)
                hit = min(hit, _line_circle_hit(x, y, c, s, linear_m, ax, ay, radius))
            else:
                hit = _arc_segment_hit(
                    cx, cy, rho, phi0, ccw, linear_m, ax + nx, ay + ny, bx + nx, by + ny
                )
                hit = min(hit, _arc_circle_hit(cx, cy, rho, phi0, ccw, linear_m, ax, ay, radius))
            best = min(best, hit)
    return best


@njit(cache=True)
def _rectangle(x, y, yaw, half_length, half_width):  # pragma: no cover - compiled
    """Corners (4, 2), CCW, of a robot-aligned rectangle centred on (x, y)."""
    c, s = math.cos(yaw), math.sin(yaw)
    out = np.empty((4, 2))
    for i, (lx, ly) in enumerate(((-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0))):
        out[i, 0] = x + c * lx * half_length - s * ly * half_width
        out[i, 1] = y + s * lx * half_length + c * ly * half_width
    return out


@njit(cache=True)
def _separated_along_edges_of(poly, p, q):  # pragma: no cover - compiled
    """Whether an edge normal of ``poly`` separates quadrilaterals ``p`` and ``q``."""
    for e in range(4):
        ax = poly[(e + 1) % 4, 1] - poly[e, 1]
        ay = poly[e, 0] - poly[(e + 1) % 4, 0]
        lo1 = hi1 = p[0, 0] * ax + p[0, 1] * ay
        lo2 = hi2 = q[0, 0] * ax + q[0, 1] * ay
        for v in range(1, 4):
            d1 = p[v, 0] * ax + p[v, 1] * ay
            d2 = q[v, 0] * ax + q[v, 1] * ay
            lo1, hi1 = min(lo1, d1), max(hi1, d1)
            lo2, hi2 = min(lo2, d2), max(hi2, d2)
        if hi1 < lo2 or hi2 < lo1:
            return True
    return False


@njit(cache=True)
def _vertex_edge_gap(a, b):  # pragma: no cover - compiled
    """Smallest distance from a vertex of ``a`` to an edge of ``b``."""
    best = _INF
    for v in range(4):
        for e in range(4):
            best = min(
                best,
                point_segment_distance(
                    a[v, 0], a[v, 1], b[e, 0], b[e, 1], b[(e + 1) % 4, 0], b[(e + 1) % 4, 1]
                ),
            )
    return best


@njit(cache=True)
def polygon_gap(p, q):  # pragma: no cover - compiled
    """Distance between two convex quadrilaterals; 0 when they overlap.

    Written without tuples of the two arrays, so read-only inputs (e.g. from Ray's
    object store) type-check alongside writable ones.
    """
    if not (_separated_along_edges_of(p, p, q) or _separated_along_edges_of(q, p, q)):
        return 0.0
    return min(_vertex_edge_gap(p, q), _vertex_edge_gap(q, p))


@njit(cache=True)
def rectangle_clearance(
    x, y, yaw, half_length, half_width, polygons, centres, radii
):  # pragma: no cover - compiled
    """Distance from a rectangular bumper at a pose to the nearest obstacle."""
    rect = _rectangle(x, y, yaw, half_length, half_width)
    extent = math.hypot(half_length, half_width)
    best = _INF
    for k in range(polygons.shape[0]):
        if math.hypot(centres[k, 0] - x, centres[k, 1] - y) - radii[k] - extent >= best:
            continue
        best = min(best, polygon_gap(rect, polygons[k]))
    return best


@njit(cache=True)
def first_contact_rectangle(
    x, y, yaw, linear_m, angular_rad, half_length, half_width, polygons, centres, radii
):  # pragma: no cover - compiled
    """Arc length at which a rectangular bumper first (conservatively) touches; inf if never."""
    extent = math.hypot(half_length, half_width)
    sweep = linear_m + abs(angular_rad) * extent
    steps = max(1, int(math.ceil(sweep / RECT_STEP_M)))
    for i in range(steps + 1):
        f = i / steps
        px, py, pyaw = advance_xyyaw(x, y, yaw, linear_m, angular_rad, f)
        gap = rectangle_clearance(px, py, pyaw, half_length, half_width, polygons, centres, radii)
        if gap <= 0.5 * RECT_STEP_M:
            return max(0.0, (i - 1) / steps) * linear_m if i > 0 else 0.0
    return _INF


@njit(cache=True)
def sweep_many(poses, moves, bumper, polygons, centres, radii):  # pragma: no cover - compiled
    """Drive each pose (n, 3) along its move (n, 2) ``[linear, angular]``, stopping at contact.

    ``bumper`` is ``[kind, radius, half_length, half_width]`` (kind CIRCLE or RECTANGLE).
    Returns end poses (n, 3), whether each move collided (n,) and the travelled arc
    lengths (n,).
    """
    n = poses.shape[0]
    ends = np.empty((n, 3))
    travelled = np.empty(n)
    hit = np.empty(n, dtype=np.bool_)
    for i in range(n):
        x, y, yaw = poses[i, 0], poses[i, 1], poses[i, 2]
        linear, angular = moves[i, 0], moves[i, 1]
        if bumper[0] == CIRCLE:
            contact = first_contact(x, y, yaw, linear, angular, bumper[1], polygons, centres, radii)
            hit[i] = contact <= linear
        else:
            contact = first_contact_rectangle(
                x, y, yaw, linear, angular, bumper[2], bumper[3], polygons, centres, radii
            )
            hit[i] = contact < _INF
        fraction = 1.0
        if hit[i]:
            fraction = contact / linear if linear > 0.0 else 0.0
        ends[i, 0], ends[i, 1], ends[i, 2] = advance_xyyaw(x, y, yaw, linear, angular, fraction)
        travelled[i] = linear * fraction
    return ends, hit, travelled


def as_points(points: NDArray[np.float64]) -> NDArray[np.float64]:
    """Validate and lay out an array of points (n, 2) for the kernels."""
    arr = np.ascontiguousarray(points, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"points must have shape (n, 2), got {arr.shape}")
    return arr
