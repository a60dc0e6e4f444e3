"""Reading a REP 117 scan for the classical controllers: checked, with meanings applied."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from selfnav.sim.lidar import LidarConfig


def checked_ranges(
    ranges: ArrayLike, lidar: LidarConfig, bearing_deg: float, goal_bearing_deg: float
) -> NDArray[np.float64]:
    """Ranges with REP 117 meanings made usable: ``+inf`` and ``NaN`` -> no obstacle seen
    (``+inf``), ``-inf`` (too close) -> 0; shape, sign and bearings checked."""
    r = np.asarray(ranges, dtype=np.float64)
    if r.shape != (lidar.beams,):
        raise ValueError(f"ranges must have shape ({lidar.beams},), got {r.shape}")
    if not (math.isfinite(bearing_deg) and math.isfinite(goal_bearing_deg)):
        raise ValueError("bearing_deg and goal_bearing_deg must be finite")
    if np.any(r[np.isfinite(r)] < 0):
        raise ValueError("ranges must not be negative (REP 117: too close is -inf)")
    r = np.where(np.isnan(r), np.inf, r)
    return np.where(r == -np.inf, 0.0, r)
