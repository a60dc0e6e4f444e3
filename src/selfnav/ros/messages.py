"""ROS 2 messages built without ROS, as the ``rosbags`` library's typed dataclasses.

What bag export writes and what the tests feed the navigator are the same
messages, built here once.
"""

from __future__ import annotations

from functools import cache
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from selfnav.ros.heading import yaw_quaternion


@cache
def typestore() -> Any:
    """The ROS 2 Humble message types (rosbags' built-in store)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


def header(stamp_ns: int, frame_id: str) -> Any:
    """A ``std_msgs/Header``."""
    t = typestore().types
    stamp = t["builtin_interfaces/msg/Time"](sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9)
    return t["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id)


def quaternion(yaw: float) -> Any:
    """A ``geometry_msgs/Quaternion`` of a pure yaw (REP 103)."""
    x, y, z, w = yaw_quaternion(float(yaw))
    return typestore().types["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w)


def vector3(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> Any:
    """A ``geometry_msgs/Vector3``."""
    return typestore().types["geometry_msgs/msg/Vector3"](x=float(x), y=float(y), z=float(z))


def laserscan(
    ranges: ArrayLike,
    angle_min: float,
    angle_increment: float,
    angle_max: float | None = None,
    range_min: float = 0.02,
    range_max: float = 5.6,
    stamp_ns: int = 0,
    frame_id: str = "laser",
) -> Any:
    """A ``sensor_msgs/LaserScan``; ``angle_max`` follows from the beam count unless given."""
    r = np.asarray(ranges, dtype=np.float32)
    if angle_max is None:
        angle_max = angle_min + (len(r) - 1) * angle_increment
    return typestore().types["sensor_msgs/msg/LaserScan"](
        header=header(stamp_ns, frame_id),
        angle_min=angle_min,
        angle_max=angle_max,
        angle_increment=angle_increment,
        time_increment=0.0,
        scan_time=0.1,
        range_min=range_min,
        range_max=range_max,
        ranges=r,
        intensities=np.zeros(0, dtype=np.float32),
    )


def imu(yaw: float, stamp_ns: int = 0, frame_id: str = "base_link") -> Any:
    """A ``sensor_msgs/Imu`` carrying only an orientation (zero covariances)."""
    no_cov = np.zeros(9, dtype=np.float64)
    return typestore().types["sensor_msgs/msg/Imu"](
        header=header(stamp_ns, frame_id),
        orientation=quaternion(yaw),
        orientation_covariance=no_cov,
        angular_velocity=vector3(),
        angular_velocity_covariance=no_cov,
        linear_acceleration=vector3(),
        linear_acceleration_covariance=no_cov,
    )
