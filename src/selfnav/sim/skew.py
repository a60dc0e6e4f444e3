"""Scan skew: a scan takes time while the robot moves, and de-skewing it from odometry.

A URG-04LX sweeps its beams one after another over 100 ms (beam 0 first). The
robot is driving meanwhile, so beam ``j`` leaves from the pose the robot had
``tau_j = scan_time * (1 - j / (beams - 1))`` before the scan ended, on the arc
it was driving then (a move is a constant-curvature arc, so going back ``tau``
is the same arc at a negative fraction ``-tau / period``).

The skewed scan is cast in ``SKEW_GROUPS`` runs of consecutive beams, each from
the pose at its middle beam's time: a beam's origin is then at most
``scan_time / (2 * SKEW_GROUPS)`` (12.5 ms of 100 ms) from its true one, which for
the paper's moves (0.45 m and 20.4 deg in 3.2 s) is under 1.8 mm and 0.08 deg,
five times below the datasheet's 10 mm range noise.

De-skewing undoes it as far as odometry knows the motion: each beam's return is
placed from the pose odometry gives for its time, carried into the frame of the
scan's end, and binned back onto the beam nearest its new angle (nearest return
wins); a beam no return lands on keeps its own reading. Odometry sees the
commanded arc, not the slip, so a slipping robot's scan is not fully repaired.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from selfnav.sim.kinematics import advance_xyyaw
from selfnav.sim.lidar import Lidar, LidarConfig, cast_candidates, encode, grid_candidates

#: Runs of beams cast from one pose in a skewed scan.
SKEW_GROUPS = 4


def beam_fractions(config: LidarConfig, scan_time_s: float, period_s: float) -> NDArray:
    """Each beam's time before the scan's end, as a (negative) fraction of a move."""
    j = np.arange(config.beams, dtype=np.float64)
    return -(scan_time_s * (1.0 - j / (config.beams - 1))) / period_s


def _groups(beams: int) -> NDArray[np.int64]:
    return np.linspace(0, beams, SKEW_GROUPS + 1).round().astype(np.int64)


@njit(cache=True)
def _cast_skewed(
    poses,
    velocity,
    bounds,
    fractions,
    cos_b,
    sin_b,
    angle_min,
    inc,
    max_range,
    min_range,
    polygons,
    centres,
    radii,
    meta,
    start,
    items,
    firsts,
    out,
):  # pragma: no cover - compiled
    """Skewed scans of the rows whose ``velocity`` is not zero (the others are left).

    The candidates are gathered once per scan, within ``max_range`` plus the
    farthest any beam's origin lies from the scan's end (an arc is no shorter than
    its chord), and each run of beams is cast from its own pose.
    """
    for i in range(poses.shape[0]):
        linear, angular = velocity[i, 0], velocity[i, 1]
        if linear == 0.0 and angular == 0.0:
            continue
        x, y, yaw = poses[i, 0], poses[i, 1], poses[i, 2]
        reach = max_range + abs(linear) * abs(fractions[0]) + 1e-9
        cand = grid_candidates(x, y, yaw, 0.0, reach, centres, radii, meta, start, items, firsts)
        for g in range(bounds.shape[0] - 1):
            a, b = bounds[g], bounds[g + 1]
            sub = out[i, a:b]
            for j in range(sub.shape[0]):
                sub[j] = math.inf
            gx, gy, gyaw = advance_xyyaw(x, y, yaw, linear, angular, fractions[g])
            lo = angle_min + a * inc
            cast_candidates(
                gx,
                gy,
                gyaw,
                cand,
                cos_b[a:b],
                sin_b[a:b],
                lo,
                inc,
                lo - inc,
                lo + (b - a) * inc,
                max_range,
                polygons,
                centres,
                radii,
                sub,
            )
            encode(sub, max_range, min_range)


def skewed_scans(
    lidar: Lidar,
    poses: NDArray[np.float64],
    velocity: NDArray[np.float64],
    scan_time_s: float,
    period_s: float,
) -> NDArray[np.float64]:
    """Exact scans (n, beams) ending at ``poses`` (n, 3) while driving ``velocity`` (n, 2).

    ``velocity`` is each robot's ``[linear_m, angular_rad]`` per move of ``period_s``
    (its command); a row of zeros is a robot standing still, scanned unskewed.
    """
    poses = np.ascontiguousarray(poses, dtype=np.float64)
    velocity = np.ascontiguousarray(velocity, dtype=np.float64).reshape(len(poses), 2)
    out = np.empty((len(poses), lidar.config.beams))
    still = ~velocity.any(axis=1)
    out[still] = lidar.scan_many(poses[still])
    bounds = _groups(lidar.config.beams)
    mid = (bounds[:-1] + bounds[1:] - 1) / 2.0
    tau = scan_time_s * (1.0 - mid / (lidar.config.beams - 1))
    c, o = lidar.config, lidar.obstacles
    cos_b, sin_b = np.cos(c.angles()), np.sin(c.angles())
    _cast_skewed(
        poses,
        velocity,
        bounds,
        np.ascontiguousarray(-tau / period_s),
        cos_b,
        sin_b,
        c.angle_min,
        c.angle_increment,
        c.max_range_m,
        c.min_range_m,
        o.polygons,
        o.centres,
        o.radii,
        o.grid.meta,
        o.grid.start,
        o.grid.items,
        o.grid.firsts,
        out,
    )
    return out


def deskew(
    ranges: NDArray[np.float64],
    config: LidarConfig,
    odometry: tuple[float, float],
    scan_time_s: float,
    period_s: float,
) -> NDArray[np.float64]:
    """A skewed scan as seen from its end pose, moved by odometry's ``[linear, angular]``."""
    linear, angular = odometry
    if (linear == 0.0 and angular == 0.0) or scan_time_s == 0.0:
        return ranges
    frac = beam_fractions(config, scan_time_s, period_s)
    length, turn = linear * frac, angular * frac
    half = 0.5 * turn
    safe = np.where(np.abs(half) > 1e-12, half, 1.0)
    chord = length * np.where(np.abs(half) > 1e-12, np.sin(safe) / safe, 1.0)
    ox, oy = chord * np.cos(half), chord * np.sin(half)  # beam origins in the end frame
    seen = np.isfinite(ranges)
    r = np.where(seen, ranges, 0.0)
    ang = config.angles() + turn
    px, py = ox + r * np.cos(ang), oy + r * np.sin(ang)
    new_r = np.hypot(px, py)
    index = np.rint((np.arctan2(py, px) - config.angle_min) / config.angle_increment)
    keep = seen & (index >= 0) & (index < config.beams)
    out = ranges.copy()
    landed = np.full(config.beams, math.inf)
    np.minimum.at(landed, index[keep].astype(np.intp), new_r[keep])
    hit = np.isfinite(landed)
    out[hit] = np.where(landed[hit] > config.max_range_m, math.inf, landed[hit])
    return out
