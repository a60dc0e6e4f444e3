"""Builders for ROS 2 messages (the rosbags library's types) used by the ROS tests."""

from __future__ import annotations

import math

import numpy as np
from rosbags.typesys import Stores, get_typestore

TYPES = get_typestore(Stores.ROS2_HUMBLE).types

#: The URG-04LX as urg_node publishes it.
URG_BEAMS = 683
URG_ANGLE_MIN = -2.086213718
URG_ANGLE_MAX = 2.092349435


def laserscan(ranges, angle_min, angle_increment, angle_max=None, range_min=0.02, range_max=5.6):
    ranges = np.asarray(ranges, dtype=np.float32)
    if angle_max is None:
        angle_max = angle_min + (len(ranges) - 1) * angle_increment
    header = TYPES["std_msgs/msg/Header"](
        stamp=TYPES["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id="laser"
    )
    return TYPES["sensor_msgs/msg/LaserScan"](
        header=header,
        angle_min=angle_min,
        angle_max=angle_max,
        angle_increment=angle_increment,
        time_increment=0.0,
        scan_time=0.1,
        range_min=range_min,
        range_max=range_max,
        ranges=ranges,
        intensities=np.zeros(0, np.float32),
    )


def imu(yaw):
    header = TYPES["std_msgs/msg/Header"](
        stamp=TYPES["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id="base_link"
    )
    quat = TYPES["geometry_msgs/msg/Quaternion"](
        x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)
    )
    zero = TYPES["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
    cov = np.zeros(9)
    return TYPES["sensor_msgs/msg/Imu"](
        header=header,
        orientation=quat,
        orientation_covariance=cov,
        angular_velocity=zero,
        angular_velocity_covariance=cov,
        linear_acceleration=zero,
        linear_acceleration_covariance=cov,
    )
