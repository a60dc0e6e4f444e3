"""Frames and angle conventions shared by every layer.

World poses follow ROS REP 103 (x east, y north, yaw counter-clockwise from
east, radians). The robot's compass reads a *bearing*: degrees clockwise from
north. The goal is a bearing too, never hard-coded north; what the robot acts on
is its heading offset from the goal and the sector that offset falls in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

import numpy as np
from numba.extending import register_jitable
from numpy.typing import ArrayLike, NDArray

#: Half-width of the goal-facing sector N (and of S around the opposite), degrees.
SECTOR_HALF_WIDTH_DEG = 20.0


def wrap_deg(angle_deg: ArrayLike) -> NDArray[np.float64]:
    """Wrap degrees into (-180, 180]; works on scalars and arrays."""
    return 180.0 - np.mod(180.0 - np.asarray(angle_deg, dtype=np.float64), 360.0)


def wrap_rad(angle_rad: float) -> float:
    """Wrap radians into (-pi, pi]."""
    return math.pi - (math.pi - angle_rad) % (2.0 * math.pi)


@register_jitable  # also callable from compiled loops (evaluation.compiled_runs)
def yaw_to_bearing_deg(yaw_rad: ArrayLike) -> NDArray[np.float64]:
    """REP 103 yaw (CCW from east) to a compass bearing (CW from north) in [0, 360)."""
    return np.mod(90.0 - np.degrees(yaw_rad), 360.0)


def bearing_to_yaw(bearing_deg: float) -> float:
    """Compass bearing (CW from north, degrees) to REP 103 yaw in (-pi, pi]."""
    return wrap_rad(math.radians(90.0 - bearing_deg))


def heading_offset_deg(
    bearing_deg: ArrayLike, goal_bearing_deg: float = 0.0
) -> NDArray[np.float64]:
    """Offset of the robot's bearing from the goal bearing, in (-180, 180].

    Positive means the robot faces clockwise of the goal, so the goal is on its left.
    """
    return wrap_deg(np.asarray(bearing_deg, dtype=np.float64) - goal_bearing_deg)


def goal_direction(goal_bearing_deg: float) -> tuple[float, float]:
    """Unit vector (east, north) pointing along a compass bearing."""
    b = math.radians(goal_bearing_deg)
    return math.sin(b), math.cos(b)


class Sector(str, Enum):
    """Where the robot faces relative to the goal: the paper's four directions of travel."""

    N = "N"  # facing the goal, |offset| <= 20 deg
    E = "E"  # goal on the robot's left, 20 < offset < 160
    S = "S"  # facing away, |offset| >= 160
    W = "W"  # goal on the robot's right, -160 < offset < -20


def sector_of(bearing_deg: float, goal_bearing_deg: float = 0.0) -> Sector:
    """The sector of a compass bearing relative to the goal bearing."""
    off = float(heading_offset_deg(bearing_deg, goal_bearing_deg))
    if abs(off) <= SECTOR_HALF_WIDTH_DEG:
        return Sector.N
    if abs(off) >= 180.0 - SECTOR_HALF_WIDTH_DEG:
        return Sector.S
    return Sector.E if off > 0 else Sector.W


def sector_names(bearing_deg: ArrayLike, goal_bearing_deg: float = 0.0) -> NDArray[np.object_]:
    """:func:`sector_of` for an array of bearings, as the letters ``"N"``, ``"E"``, ..."""
    off = heading_offset_deg(bearing_deg, goal_bearing_deg)
    out = np.where(off > 0, "E", "W").astype(object)
    out[np.abs(off) <= SECTOR_HALF_WIDTH_DEG] = "N"
    out[np.abs(off) >= 180.0 - SECTOR_HALF_WIDTH_DEG] = "S"
    return out


@dataclass(frozen=True)
class Pose:
    """A planar pose in the world frame (REP 103): metres and radians."""

    x: float
    y: float
    yaw: float

    def __post_init__(self) -> None:
        for name in ("x", "y", "yaw"):
            value = getattr(self, name)
            if not isinstance(value, (int, float, np.floating, np.integer)) or not math.isfinite(
                value
            ):
                raise ValueError(f"Pose.{name} must be a finite number, got {value!r}")
            object.__setattr__(self, name, float(value))

    @property
    def bearing_deg(self) -> float:
        """The compass bearing this pose faces, degrees clockwise from north."""
        return float(yaw_to_bearing_deg(self.yaw))

    def as_array(self) -> NDArray[np.float64]:
        """The pose as a float64 array ``[x, y, yaw]``."""
        return np.array([self.x, self.y, self.yaw], dtype=np.float64)

    @classmethod
    def from_array(cls, values: ArrayLike) -> Pose:
        """Build a pose from any ``[x, y, yaw]`` sequence."""
        x, y, yaw = np.asarray(values, dtype=np.float64).reshape(3)
        return cls(float(x), float(y), float(yaw))
