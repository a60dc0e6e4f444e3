"""Scans as the paper's tiny grey images: a 1x67 lidar row, or 2x67 with a compass row.

Pixel rules (SPEC section 4):

* lidar row: ``round(255 * min(r, max) / max)``; ``+inf`` (nothing in range) and
  ``NaN`` (invalid) map to 255 like a free beam, ``-inf`` (too close) to 0;
* compass row: the column whose beam points at world bearing ``b`` gets
  ``round(255 * (1 - |wrap(b - goal)| / 180))``: white towards the goal.

Rounding is half-up, as MATLAB's ``round`` does for these non-negative values.
Column ``k`` is beam ``10 k`` of the scan (LaserScan order, robot's right first).
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from selfnav.frames import wrap_deg
from selfnav.readings import check_scan, usable_ranges
from selfnav.sim.lidar import LidarConfig

Downsample = Literal["stride", "min"]

#: One pixel every this many beams: 667 beams give 67 columns.
DOWNSAMPLE_FACTOR = 10
#: Pixels at or above this value are left alone by the paper's augmentation.
AUGMENT_BELOW = 200


def image_width(beams: int = 667, factor: int = DOWNSAMPLE_FACTOR) -> int:
    """Columns of an image made from ``beams`` ranges (67 for the URG-04LX)."""
    return -(-beams // factor)


def downsample(
    ranges: ArrayLike, method: Downsample = "stride", factor: int = DOWNSAMPLE_FACTOR
) -> NDArray[np.float64]:
    """One range every ``factor`` beams (``stride``) or the nearest of each window (``min``).

    Works on one scan (beams,) or a batch (n, beams). ``min`` cannot miss a thin
    obstacle between sampled beams; ``NaN`` beams are ignored unless a whole
    window is invalid.
    """
    r = np.asarray(ranges, dtype=np.float64)
    if method == "stride":
        return r[..., ::factor].copy()
    if method == "min":
        starts = np.arange(0, r.shape[-1], factor)
        filled = np.where(np.isnan(r), np.inf, r)
        pooled = np.minimum.reduceat(filled, starts, axis=-1)
        all_nan = np.logical_and.reduceat(np.isnan(r), starts, axis=-1)
        return np.where(all_nan, np.nan, pooled)
    raise ValueError(f"unknown downsampling {method!r}: expected 'stride' or 'min'")


def _round_half_up(values: NDArray[np.float64]) -> NDArray[np.uint8]:
    return np.floor(values + 0.5).clip(0, 255).astype(np.uint8)


def lidar_row(ranges: ArrayLike, max_range_m: float = 5.6) -> NDArray[np.uint8]:
    """Pixels of the lidar row from (already downsampled) ranges; any leading shape."""
    r = usable_ranges(np.asarray(ranges, dtype=np.float64), max_range_m)
    return _round_half_up(255.0 * r / max_range_m)


def compass_row(
    bearing_deg: ArrayLike, goal_bearing_deg: float, beam_angles_rad: NDArray[np.float64]
) -> NDArray[np.uint8]:
    """Pixels of the compass row for one bearing or a batch (n,) of bearings."""
    bearing = np.asarray(bearing_deg, dtype=np.float64)[..., None]
    beam_bearing = bearing - np.degrees(beam_angles_rad)  # bearings turn clockwise
    off = np.abs(wrap_deg(beam_bearing - goal_bearing_deg))
    return _round_half_up(255.0 * (1.0 - off / 180.0))


def scan_to_image(
    ranges: ArrayLike,
    bearing_deg: ArrayLike,
    goal_bearing_deg: float = 0.0,
    rows: int = 2,
    downsampling: Downsample = "stride",
    lidar: LidarConfig | None = None,
) -> NDArray[np.uint8]:
    """A scan as a uint8 image (rows, 67): ``rows=1`` lidar only, ``rows=2`` compass on top.

    Batches work too: ranges (n, beams) and bearings (n,) give (n, rows, 67).
    """
    lidar = lidar or LidarConfig()
    r = check_scan(ranges, lidar.beams, max_invalid_fraction=1.0)
    if rows not in (1, 2):
        raise ValueError(f"rows must be 1 (1x67) or 2 (2x67), got {rows!r}")
    bottom = lidar_row(downsample(r, downsampling), lidar.max_range_m)
    if rows == 1:
        return bottom[..., None, :]
    bearing = np.asarray(bearing_deg, dtype=np.float64)
    if bearing.shape != r.shape[:-1]:
        raise ValueError(
            f"need one bearing per scan: ranges {r.shape} but bearing_deg {bearing.shape}"
        )
    if not np.all(np.isfinite(bearing)):
        raise ValueError("bearing_deg must be finite")
    if not math.isfinite(goal_bearing_deg):
        raise ValueError(f"goal_bearing_deg must be finite, got {goal_bearing_deg!r}")
    angles = lidar.angles()[::DOWNSAMPLE_FACTOR]
    top = compass_row(bearing, goal_bearing_deg, angles)
    top = np.broadcast_to(top, bottom.shape)
    return np.stack([top, bottom], axis=-2)


def augment(
    images: NDArray[np.uint8], rng: np.random.Generator, max_add: int = 9
) -> NDArray[np.uint8]:
    """The paper's augmentation: add 0..``max_add`` to every lidar pixel below 200.

    Only the lidar row (the last) changes: objects appear slightly farther away,
    which never turns a good decision bad. Returns a new array.
    """
    out = np.array(images, dtype=np.uint8, copy=True)
    lidar_pixels = out[..., -1, :]
    noise = rng.integers(0, max_add + 1, size=lidar_pixels.shape, dtype=np.uint8)
    out[..., -1, :] = np.where(lidar_pixels < AUGMENT_BELOW, lidar_pixels + noise, lidar_pixels)
    return out


#: :func:`scan_pixels` codes for a scan the checks of :mod:`selfnav.readings` refuse.
PIXELS_OK, NEGATIVE_RANGE, TOO_MANY_NAN, BAD_BEARING = 0, 1, 2, 3


@njit(cache=True, nogil=True)
def scan_pixels(
    ranges, bearing, goal, column_deg, max_range, min_downsampling, rows, max_invalid, out
):  # pragma: no cover - compiled
    """One scan's image as float pixel values into ``out[1:]`` (row-major), in one call.

    The pixel rules of :func:`scan_to_image` (the same operations, so the same pixels)
    and the checks of :func:`selfnav.readings.check_scan` / ``check_bearings``, for the
    robot's per-decision path. Returns :data:`PIXELS_OK` or the code of the first
    failed check (the caller raises the readable error). ``column_deg`` is the beam
    angle of each column, degrees; ``out[0]`` is left alone.
    """
    if not (math.isfinite(bearing) and math.isfinite(goal)):
        return BAD_BEARING
    beams = ranges.shape[0]
    nan = 0
    for i in range(beams):
        r = ranges[i]
        if r != r:
            nan += 1
        elif r < 0.0 and r > -math.inf:
            return NEGATIVE_RANGE
    if nan > max_invalid * beams:
        return TOO_MANY_NAN
    width = column_deg.shape[0]
    lidar = 1 + (rows - 1) * width
    for c in range(width):
        start = c * DOWNSAMPLE_FACTOR
        d = ranges[start]
        if min_downsampling:
            d = math.inf
            valid = False
            for i in range(start, min(start + DOWNSAMPLE_FACTOR, beams)):
                r = ranges[i]
                if r == r:
                    valid = True
                    d = min(d, r)
            if not valid:
                d = math.nan
        # usable_ranges: NaN and +inf read as free (max range), -inf as 0.
        u = max_range if (d != d or d > max_range) else max(d, 0.0)
        out[lidar + c] = math.floor(255.0 * u / max_range + 0.5)
        if rows == 2:
            a = (bearing - column_deg[c]) - goal
            off = abs(180.0 - (180.0 - a) % 360.0)
            out[1 + c] = math.floor(255.0 * (1.0 - off / 180.0) + 0.5)
    return PIXELS_OK
