"""ROS 2 messages for the ROS tests: the project's own builders and the URG-04LX layout."""

from __future__ import annotations

import pytest

# The message builders use rosbags' type store (the bag extra); without it the ROS tests skip.
pytest.importorskip("rosbags", reason="the bag extra: pip install selfnav[bag]")

from selfnav.ros.laserscan import URG_LAYOUT
from selfnav.ros.messages import imu, laserscan

__all__ = ["URG_ANGLE_MAX", "URG_ANGLE_MIN", "URG_BEAMS", "imu", "laserscan"]

#: The URG-04LX as urg_node publishes it.
URG_BEAMS = URG_LAYOUT.beams
URG_ANGLE_MIN = URG_LAYOUT.angle_min
URG_ANGLE_MAX = URG_LAYOUT.angle_max
