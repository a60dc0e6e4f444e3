"""Reading the robot's sensors by one rule, wherever a scan or a bearing comes in.

Ranges follow ROS REP 117, and every consumer (images, every controller, the
Gymnasium environment) applies the same meanings:

* ``+inf`` - nothing within range: free space;
* ``NaN`` - an invalid beam (a dropout, a sensor error code): read as free space
  for that beam, but a scan in which more than ``max_invalid_fraction`` of the
  beams are invalid is refused - a dead lidar returns NaN everywhere, and reading
  that as open space would drive the robot into the first wall;
* ``-inf`` - closer than the sensor's minimum range: distance 0;
* a negative finite range is not a reading at all and is refused.

Compass bearings must be finite; a non-finite bearing or goal bearing is refused.
Refusals are ``ValueError`` naming the input, so a controller never decides on bad data.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: Share of invalid (NaN) beams above which a scan is refused as a faulty lidar.
MAX_INVALID_FRACTION = 0.5


def check_scan(
    ranges: ArrayLike,
    beams: int,
    max_invalid_fraction: float = MAX_INVALID_FRACTION,
    name: str = "ranges",
) -> NDArray[np.float64]:
    """``ranges`` as float64 (one scan ``(beams,)`` or a batch ``(n, beams)``), checked.

    Raises:
        ValueError: naming ``name``, for a wrong shape, a negative finite range, or a
            scan with more than ``max_invalid_fraction`` of its beams NaN.
    """
    if ranges is None:
        raise ValueError(f"{name}: expected {beams} ranges, got None")
    try:
        r = np.asarray(ranges, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected {beams} numbers (metres)") from None
    if r.ndim not in (1, 2) or r.shape[-1] != beams:
        raise ValueError(f"{name}: expected shape ({beams},), got {r.shape}")
    if np.any((r < 0.0) & np.isfinite(r)):
        raise ValueError(f"{name}: negative ranges (REP 117: too close is -inf)")
    invalid = np.count_nonzero(np.isnan(r), axis=-1)
    worst = int(np.max(invalid))
    if worst > max_invalid_fraction * beams:
        raise ValueError(
            f"{name}: {worst} of {beams} beams are NaN (invalid, REP 117): the lidar looks "
            "faulty; refusing to read that as open space"
        )
    return r


def usable_ranges(ranges: NDArray[np.float64], free_m: float = math.inf) -> NDArray[np.float64]:
    """Distances with the REP 117 meanings applied: ``+inf`` and ``NaN`` become ``free_m``
    (a free beam: ``+inf``, or the maximum range for pixels), ``-inf`` becomes 0."""
    return np.maximum(np.fmin(ranges, free_m), 0.0)


def check_bearings(bearing_deg: float, goal_bearing_deg: float) -> None:
    """Refuse a non-finite compass bearing or goal bearing, naming which."""
    for name, value in (("bearing_deg", bearing_deg), ("goal_bearing_deg", goal_bearing_deg)):
        if not math.isfinite(value):
            raise ValueError(f"{name} must be a finite compass bearing, got {value!r}")


def read_scan(
    ranges: ArrayLike,
    beams: int,
    bearing_deg: float,
    goal_bearing_deg: float,
    free_m: float = math.inf,
    max_invalid_fraction: float = MAX_INVALID_FRACTION,
) -> NDArray[np.float64]:
    """What a controller does with its inputs: check the scan and the bearings, then
    return :func:`usable_ranges` of the scan."""
    check_bearings(bearing_deg, goal_bearing_deg)
    return usable_ranges(check_scan(ranges, beams, max_invalid_fraction), free_m)
