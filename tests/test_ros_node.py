"""``selfnav-ros`` on a real DDS graph: QoS, stale data, bad input, signals, parameters."""

from __future__ import annotations

import math
import signal
import time

import numpy as np
import pytest
from rosgraph import NodeProcess, Probe, is_stop, rclpy_message, require_ros, run_to_exit

from selfnav import LidarConfig
from selfnav.ros import messages

require_ros()

from geometry_msgs.msg import Twist
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu, LaserScan

pytestmark = pytest.mark.ros
MODEL = LidarConfig()


class Feeder:
    """A probe that plays a lidar and an IMU towards the node, and hears its cmd_vel."""

    def __init__(self, reliability: str = "best_effort") -> None:
        self.probe = Probe()
        qos = QoSProfile(depth=5, reliability=ReliabilityPolicy[reliability.upper()])
        self.scan_pub = self.probe.node.create_publisher(LaserScan, "scan", qos)
        self.imu_pub = self.probe.node.create_publisher(Imu, "imu", qos)
        self.cmds = self.probe.listen(Twist, "cmd_vel")
        self.sent_cmds = self.probe.listen_sent(Twist, "cmd_vel")
        self.last_scan_stamp_s = -math.inf

    def scan(self, ranges=None, **fields) -> None:
        ranges = np.full(MODEL.beams, np.inf) if ranges is None else ranges
        fields = {"angle_min": MODEL.angle_min, "angle_increment": MODEL.angle_increment} | fields
        stamp_ns = self.probe.now_ns()
        msg = messages.laserscan(ranges, stamp_ns=stamp_ns, **fields)
        self.scan_pub.publish(rclpy_message(msg, LaserScan))
        self.last_scan_stamp_s = stamp_ns * 1e-9

    def imu(self, norm: float = 1.0) -> None:
        msg = rclpy_message(messages.imu(math.pi / 2, stamp_ns=self.probe.now_ns()), Imu)
        q = msg.orientation
        q.x, q.y, q.z, q.w = (norm * v for v in (q.x, q.y, q.z, q.w))
        self.imu_pub.publish(msg)

    def good(self) -> None:
        self.scan()
        self.imu()

    def moving_since(self, t: float) -> bool:
        return any(not is_stop(m) for when, m in self.cmds if when > t)

    def drive_until_moving(self, node: NodeProcess, timeout: float = 30.0) -> None:
        since = time.monotonic()
        assert self.probe.spin_until(lambda: self.moving_since(since), timeout, self.good), (
            node.log()
        )


@pytest.fixture
def feeder():
    f = Feeder()
    yield f
    f.probe.close()


@pytest.mark.parametrize(
    ("reliability", "sig"),
    [("best_effort", signal.SIGINT), ("reliable", signal.SIGTERM)],
)
def test_either_qos_drives_the_robot_and_a_signal_leaves_a_zero_twist_last(
    tmp_path, reliability, sig
):
    feeder = Feeder(reliability)
    try:
        with NodeProcess("node", tmp_path / "nav.log", controller="greedy") as nav:
            feeder.drive_until_moving(nav)
            status = nav.stop(sig)
            feeder.probe.spin_for(0.5)
    finally:
        feeder.probe.close()
    log = nav.log()
    assert status == 0, log
    assert "Traceback" not in log and "incompatible QoS" not in log
    assert is_stop(feeder.cmds[-1][1])  # the shutdown's zero Twist comes last ...
    assert not is_stop(feeder.cmds[-2][1])  # ... and it stopped a moving robot
    assert "published a zero Twist" in log


def test_a_stale_scan_stops_the_robot_within_max_age_and_one_period(tmp_path, feeder):
    max_age, rate = 0.5, 20.0
    with NodeProcess(
        "node", tmp_path / "nav.log", controller="greedy", max_age_s=max_age, rate_hz=rate
    ) as nav:
        feeder.drive_until_moving(nav)
        feeder.scan()  # the last scan; the heading stays fresh
        last = feeder.last_scan_stamp_s
        sent = feeder.sent_cmds
        stopped = lambda: any(is_stop(m) for when, m in sent if when > last)  # noqa: E731
        assert feeder.probe.spin_until(stopped, 5.0, feeder.imu), nav.log()
        first_stop = min(when for when, m in sent if when > last and is_stop(m))
        feeder.drive_until_moving(nav)  # fresh scans again: it drives on
        nav.stop()
    # on the wire: the zero Twist's publication time against the last scan's stamp. A
    # decision's move lasts 3.2 s, so only the stale scan stops it, and no later than
    # max_age + one period (plus 0.1 s for the node's scheduling on a shared machine)
    delay = first_stop - last
    assert max_age <= delay <= max_age + 1.0 / rate + 0.1, delay
    assert "scan older than 0.5 s" in nav.log()


BAD_INPUTS = {
    "inconsistent angle fields": (
        lambda f: (f.scan(np.ones(MODEL.beams), angle_max=0.5), f.imu()),
        "scan angles disagree",
    ),
    "empty ranges": (
        lambda f: (f.scan(np.zeros(0), angle_min=-1.0, angle_max=-1.0), f.imu()),
        "scan has no ranges",
    ),
    "all-NaN ranges": (
        lambda f: (f.scan(np.full(MODEL.beams, np.nan)), f.imu()),
        "scan has no valid range",
    ),
    "non-unit quaternion": (
        lambda f: (f.scan(), f.imu(norm=1.5)),
        "not a unit quaternion",
    ),
}


def test_bad_input_is_logged_keeps_the_robot_stopped_and_good_data_recovers(tmp_path, feeder):
    with NodeProcess("node", tmp_path / "nav.log", controller="greedy") as nav:
        for name, (publish_bad, _) in BAD_INPUTS.items():
            feeder.drive_until_moving(nav)
            start = time.monotonic()
            feeder.probe.spin_until(lambda: False, 1.0, lambda: publish_bad(feeder))  # noqa: B023
            settled = [m for when, m in feeder.cmds if when > start + 0.3]
            assert settled and all(is_stop(m) for m in settled), name
        feeder.drive_until_moving(nav)
        nav.stop()
    log = nav.log()
    for name, (_, reason) in BAD_INPUTS.items():
        assert reason in log, name
    assert "usable again" in log


@pytest.mark.parametrize(
    ("params", "named"),
    [
        ({"controller": "no-such-controller"}, "unknown controller 'no-such-controller'"),
        ({"rate_hz": -1.0}, "rate_hz must be > 0"),
        ({"max_age_s": -0.5}, "max_age_s must be > 0"),
        ({"goal_x": "nan", "goal_y": 3.0}, "goal_x must be finite"),
    ],
)
def test_a_bad_parameter_is_one_logged_error_and_exit_status_2(tmp_path, params, named):
    log_path = tmp_path / "nav.log"
    assert run_to_exit("node", log_path, **params) == 2
    log = log_path.read_text()
    errors = [line for line in log.splitlines() if "[ERROR]" in line]
    assert len(errors) == 1 and named in errors[0], log
    assert "Traceback" not in log
