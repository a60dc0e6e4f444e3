"""ROS 2 messages for the ROS tests: the project's own builders and the URG-04LX layout."""

from __future__ import annotations

import pytest

# The message builders use rosbags' type store (the bag extra); without it the ROS tests skip.
pytest.importorskip("rosbags", reason="the bag extra: pip install selfnav[bag]")

from selfnav.ros.messages import imu, laserscan

__all__ = ["URG_ANGLE_MAX", "URG_ANGLE_MIN", "URG_BEAMS", "imu", "laserscan"]

#: The URG-04LX as urg_node publishes it.
URG_BEAMS = 683
URG_ANGLE_MIN = -2.086213718
URG_ANGLE_MAX = 2.092349435
