"""Headings and goals from ROS messages: IMU quaternions, compass bearings, goal points."""

from __future__ import annotations

import math
from typing import Any

from selfnav.frames import yaw_to_bearing_deg


def quaternion_yaw(x: float, y: float, z: float, w: float) -> float:
    """Yaw (rad, CCW from east per REP 103) of an orientation quaternion."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


#: How far an orientation's norm may be from 1 (float32 drivers round to ~1e-7).
UNIT_TOLERANCE = 1e-3


def imu_bearing_deg(msg: Any) -> float:
    """Compass bearing (deg CW from north) from a ``sensor_msgs/Imu`` orientation (ENU).

    Raises:
        ValueError: no orientation (covariance[0] = -1, as sensor_msgs/Imu marks it), or
            not a unit quaternion (a driver fault: its yaw cannot be trusted).
    """
    covariance = getattr(msg, "orientation_covariance", None)
    if covariance is not None and len(covariance) and covariance[0] == -1.0:
        raise ValueError("IMU reports no orientation (orientation_covariance[0] = -1)")
    q = msg.orientation
    values = (float(q.x), float(q.y), float(q.z), float(q.w))
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f"IMU orientation has non-finite components {values}")
    norm = math.sqrt(sum(v * v for v in values))
    if abs(norm - 1.0) > UNIT_TOLERANCE:
        raise ValueError(f"IMU orientation is not a unit quaternion (norm {norm:.4g})")
    return float(yaw_to_bearing_deg(quaternion_yaw(*values)))


def yaw_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """The (x, y, z, w) quaternion of a pure yaw."""
    return 0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)


def bearing_to_point_deg(x: float, y: float, goal_x: float, goal_y: float) -> float:
    """Compass bearing from a position to a goal point, degrees CW from north."""
    return float(yaw_to_bearing_deg(math.atan2(goal_y - y, goal_x - x)))
