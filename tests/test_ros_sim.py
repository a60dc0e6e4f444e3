"""``selfnav-ros-sim`` on a real DDS graph: what it publishes, and how it drives."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from rosgraph import NodeProcess, Probe, odom_pose, require_ros

from selfnav import Decision, Pose, RobotConfig, Simulator
from selfnav.frames import wrap_rad, yaw_to_bearing_deg
from selfnav.ros.graph import sensor_qos
from selfnav.ros.heading import imu_bearing_deg
from selfnav.ros.laserscan import URG_LAYOUT, scan_geometry
from selfnav.sim.kinematics import Move, advance
from selfnav.sim.lidar import Lidar

require_ros()

from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, LaserScan
from std_msgs.msg import Bool

pytestmark = pytest.mark.ros


class Driver:
    """A probe that drives the simulated robot with Twists and watches what it publishes."""

    def __init__(self) -> None:
        self.probe = Probe("driver")
        self.cmd = self.probe.node.create_publisher(Twist, "cmd_vel", 10)
        self.clock = self.probe.listen(Clock, "/clock", sensor_qos())
        self.odom = self.probe.listen(Odometry, "odom")
        self.scans = self.probe.listen(LaserScan, "scan", sensor_qos())
        self.imu = self.probe.listen(Imu, "imu", sensor_qos())
        self.bumper = self.probe.listen(Bool, "bumper")

    def wait_for_data(self, sim: NodeProcess) -> None:
        ready = lambda: self.clock and self.odom and self.scans and self.imu  # noqa: E731
        assert self.probe.spin_until(ready, 30.0), sim.log()

    def twist(self, linear: float, angular: float) -> None:
        msg = Twist()
        msg.linear.x, msg.angular.z = float(linear), float(angular)
        self.cmd.publish(msg)

    def hold(self, linear: float, angular: float, duration_s: float) -> float:
        """Drive (linear, angular) for ``duration_s``, then stop; the sim runs at real time
        (factor 1), so wall time is simulated time. Returns the duration as published:
        from the first Twist to the stop, by the system clock that DDS stamps them with."""
        start = time.monotonic()
        end, again = start + duration_s, start
        first_ns = time.time_ns()
        while (now := time.monotonic()) < end:
            if now >= again:  # repeated well within the sim's cmd_vel timeout
                self.twist(linear, angular)
                again += 0.1
            time.sleep(max(0.0, min(end, again) - time.monotonic()))
        stop_ns = time.time_ns()
        self.twist(0.0, 0.0)
        return (stop_ns - first_ns) * 1e-9

    def settled_pose(self) -> tuple[float, float, float]:
        """The pose once odometry reports the robot standing still."""
        count = len(self.odom)
        still = lambda: len(self.odom) > count + 2 and self.odom[-1][1].twist.twist.linear.x == 0.0  # noqa: E731
        assert self.probe.spin_until(still, 10.0)
        return odom_pose(self.odom[-1][1])


@pytest.fixture
def driver():
    d = Driver()
    yield d
    d.probe.close()


def test_published_twists_are_integrated_exactly_and_sensors_match_the_pose(
    tmp_path, driver, default_world
):
    params = {"scan_layout": "urg", "real_time_factor": 1.0, "odom_rate_hz": 50.0}
    # A loaded machine can stall this process past the default 0.5 s between repeats.
    params["cmd_timeout_s"] = 5.0
    with NodeProcess("sim_node", tmp_path / "sim.log", **params) as sim:
        driver.wait_for_data(sim)
        ref, robot = Simulator(default_world, seed=0), RobotConfig()
        x, y, yaw = odom_pose(driver.odom[-1][1])
        assert (x, y, yaw) == pytest.approx(ref.pose.as_array().tolist())

        # sensors at the start pose, standing still
        scan = driver.scans[-1][1]
        assert scan.header.frame_id == "laser" and len(scan.ranges) == URG_LAYOUT.beams
        geometry = scan_geometry(scan)  # its angle fields agree with each other
        assert geometry.angle_min == pytest.approx(URG_LAYOUT.angle_min, abs=1e-6)
        urg = Lidar(default_world.obstacles, URG_LAYOUT.lidar())
        expected = urg.scan(x, y, yaw + URG_LAYOUT.centre).astype(np.float32)
        np.testing.assert_array_equal(np.asarray(scan.ranges, dtype=np.float32), expected)
        bearing = imu_bearing_deg(driver.imu[-1][1])
        assert bearing == pytest.approx(float(yaw_to_bearing_deg(yaw)), abs=1e-6)

        # the arcs of what was published, however well this process kept time; in
        # lockstep (below) the same Twists end exactly where Simulator.step ends
        expected = ref.pose
        for decision in (Decision.LEFT, Decision.STRAIGHT, Decision.RIGHT):
            v, w = robot.velocity(decision)
            held = driver.hold(v, w, robot.decision_period_s)
            # a loaded machine may hold it longer; the arc is judged by what was held
            assert held >= robot.decision_period_s - 0.01
            expected = advance(expected, Move(v * held, w * held))
            x, y, yaw = driver.settled_pose()
            assert math.dist((x, y), (expected.x, expected.y)) <= 1e-4, decision
            assert abs(math.degrees(wrap_rad(yaw - expected.yaw))) <= 0.01, decision
        clock, odom = driver.clock[-1][1].clock, driver.odom[-1][1].header.stamp
        assert abs((clock.sec - odom.sec) + (clock.nanosec - odom.nanosec) * 1e-9) < 0.5
        sim.stop()
    assert not any(m.data for _, m in driver.bumper)


def test_in_lockstep_decision_twists_end_exactly_where_simulator_step_ends(
    tmp_path, driver, default_world
):
    """A controller that answers every step and scan (as lockstep asks) with a plan of
    decisions, each held for its period: the moves are Simulator.step's, to rounding."""
    robot, decisions = RobotConfig(), (Decision.LEFT, Decision.STRAIGHT, Decision.RIGHT)
    plan: list[tuple[float, float, float, float]] = []  # start, end, linear, angular

    def answer(t_s: float) -> None:
        now = [(v, w) for start, end, v, w in plan if start - 1e-9 <= t_s < end - 1e-9]
        driver.twist(*(now[0] if now else (0.0, 0.0)))

    node = driver.probe.node
    node.create_subscription(Clock, "/clock", lambda m: answer(_seconds(m.clock)), sensor_qos())
    node.create_subscription(LaserScan, "scan", lambda m: answer(_seconds(m.header.stamp)), 10)
    params = {"lockstep": True, "clock_rate_hz": 10.0, "odom_rate_hz": 10.0}
    with NodeProcess("sim_node", tmp_path / "sim.log", **params) as sim:
        driver.wait_for_data(sim)
        t = round(_seconds(driver.clock[-1][1].clock), 1) + 1.0
        for decision in decisions:
            plan.append((t, t + robot.decision_period_s, *robot.velocity(decision)))
            t += robot.decision_period_s + 0.5
        done = lambda: _seconds(driver.odom[-1][1].header.stamp) >= t  # noqa: E731
        assert driver.probe.spin_until(done, 60.0), sim.log()
        sim.stop()
    ref = Simulator(default_world, seed=0)
    for decision in decisions:
        ref.step(decision)
    x, y, yaw = odom_pose(driver.odom[-1][1])
    assert (x, y, yaw) == pytest.approx(ref.pose.as_array().tolist(), abs=1e-9)


def _seconds(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def test_the_bumper_stops_the_robot_at_the_wall_and_says_so(tmp_path, driver, make_world):
    world = make_world()
    world_file = tmp_path / "world.json"
    world.save(world_file)
    start = {"start_x": 10.0, "start_y": 1.0, "start_yaw": -math.pi / 2}  # facing the south wall
    with NodeProcess("sim_node", tmp_path / "sim.log", world=str(world_file), **start) as sim:
        driver.wait_for_data(sim)
        driver.hold(0.5, 0.0, 1.5)
        x, y, _ = driver.settled_pose()
        ref = Simulator(world, seed=0)
        ref.reset(Pose(10.0, 1.0, -math.pi / 2))
        while not ref.step(Decision.STRAIGHT).collided:
            pass
        assert driver.probe.spin_until(lambda: driver.bumper[-1][1].data, 5.0)
        sim.stop()
    assert (x, y) == pytest.approx((ref.pose.x, ref.pose.y), abs=1e-6)
    assert "bumper contact" in sim.log()
