"""Bags as ``selfnav-ros-record`` writes them: poses on /odom, and a bad IMU refused."""

import math

import numpy as np
import pytest

pytest.importorskip("rosbags", reason="the bag extra: pip install selfnav[bag]")

from rosbags.rosbag2 import StoragePlugin, Writer
from rosmsgs import imu, laserscan

from selfnav import Decision, LidarConfig, RobotConfig
from selfnav.ros import messages
from selfnav.ros.bag import BagError, read_driven

MODEL = LidarConfig()
TOPICS = {
    "/scan": "sensor_msgs/msg/LaserScan",
    "/imu": "sensor_msgs/msg/Imu",
    "/cmd_vel": "geometry_msgs/msg/Twist",
    "/odom": "nav_msgs/msg/Odometry",
}


def _odometry(x: float, y: float, yaw: float):
    t = messages.typestore().types
    pose = t["geometry_msgs/msg/Pose"](
        position=t["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
        orientation=messages.quaternion(yaw),
    )
    twist = t["geometry_msgs/msg/Twist"](linear=messages.vector3(), angular=messages.vector3())
    return t["nav_msgs/msg/Odometry"](
        header=messages.header(0, "odom"),
        child_frame_id="base_link",
        pose=t["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
        twist=t["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=np.zeros(36)),
    )


def _twist(decision: Decision | None):
    v, w = (0.0, 0.0) if decision is None else RobotConfig().velocity(decision)
    t = messages.typestore().types
    return t["geometry_msgs/msg/Twist"](linear=messages.vector3(x=v), angular=messages.vector3(z=w))


def _write(path, steps):
    ts = messages.typestore()
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = {k: writer.add_connection(k, v, typestore=ts) for k, v in TOPICS.items()}
        for i, (topic, msg) in enumerate(steps):
            writer.write(conn[topic], i + 1, ts.serialize_cdr(msg, msg.__msgtype__))
    return path


def _scan():
    return laserscan(np.full(MODEL.beams, 3.0), MODEL.angle_min, MODEL.angle_increment)


def test_a_recorded_bag_takes_its_poses_from_odom(tmp_path):
    steps = [
        ("/odom", _odometry(1.0, 2.0, 0.5)),
        ("/imu", imu(0.5)),
        ("/scan", _scan()),
        ("/cmd_vel", _twist(Decision.LEFT)),
        ("/cmd_vel", _twist(None)),
        ("/odom", _odometry(1.5, 2.5, 0.8)),
        ("/scan", _scan()),
        ("/cmd_vel", _twist(Decision.STRAIGHT)),
    ]
    driven = read_driven(_write(tmp_path / "bag", steps))
    assert [d.decision for d in driven] == [Decision.LEFT, Decision.STRAIGHT]
    assert (driven[0].x, driven[0].y, driven[0].yaw) == pytest.approx((1.0, 2.0, 0.5))
    assert (driven[1].x, driven[1].y, driven[1].yaw) == pytest.approx((1.5, 2.5, 0.8))
    assert driven[0].bearing_deg == pytest.approx(90.0 - math.degrees(0.5))


def test_a_bag_with_an_imu_that_has_no_orientation_is_refused(tmp_path):
    bad = imu(0.5)
    bad.orientation_covariance[0] = -1.0
    steps = [("/imu", bad), ("/scan", _scan()), ("/cmd_vel", _twist(Decision.LEFT))]
    with pytest.raises(BagError, match=r"bad Imu .* no orientation"):
        read_driven(_write(tmp_path / "bag", steps))
