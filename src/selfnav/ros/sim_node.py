"""``selfnav-ros-sim``: the simulated robot as a ROS 2 node, so anything that speaks ROS
can drive it.

Publishes ``scan`` (sensor_msgs/LaserScan, REP 117, frame ``laser``), ``imu``
(sensor_msgs/Imu, yaw per REP 103, frame ``base_link``), ``odom`` (nav_msgs/Odometry,
``odom`` -> ``base_link``; the odom frame is the world frame, drift-free), ``bumper``
(std_msgs/Bool, true while the bumper is pressed) and ``/clock``; subscribes
``cmd_vel`` (geometry_msgs/Twist). Whatever velocities arrive are integrated exactly
(:class:`selfnav.ros.base.VelocityBase`), each from its publication time; a command
older than ``cmd_timeout_s`` stops the robot, and the bumper stops it at the first
contact. ``lockstep:=true`` steps time only once the controller has answered.

Simulated time runs ``real_time_factor`` times as fast as the wall clock; nodes
started with ``use_sim_time:=true`` follow it through ``/clock``, so a run can go
faster than real time. Parameters: :data:`selfnav.ros.params.SIM_PARAMS`.

    selfnav-ros-sim --ros-args -p world:=arena.json -p scan_layout:=urg
"""

from __future__ import annotations

import array
import math
import sys
import time
from typing import Any

import numpy as np

from selfnav import CompassConfig, LidarConfig, Pose, Simulator, World
from selfnav.frames import bearing_to_yaw
from selfnav.ros.base import BaseState, VelocityBase
from selfnav.ros.graph import INSTALL_HINT, have_rclpy, run_node, time_msg
from selfnav.ros.heading import yaw_quaternion
from selfnav.ros.laserscan import LAYOUTS, ScanLayout
from selfnav.ros.params import SIM_PARAMS, ParameterError, all_or_none

NODE_NAME = "selfnav_sim"
#: Frames: the world frame (ENU), the robot, and its lidar (at the robot's centre).
ODOM_FRAME, BASE_FRAME, LASER_FRAME = "odom", "base_link", "laser"


def base_from_params(values: dict[str, Any]) -> tuple[VelocityBase, ScanLayout]:
    """The simulated base and its scan layout from checked parameter values.

    Raises:
        ParameterError: an unreadable world, a start pose that is not free, or both a
            start pose and ``random_start``.
    """
    try:
        world = (
            World.load(values["world"])
            if values["world"]
            else World.generate(seed=values["world_seed"])
        )
    except (OSError, ValueError) as exc:
        raise ParameterError(f"parameter world: {exc}") from None
    layout = LAYOUTS[values["scan_layout"]]
    lidar = layout.lidar(
        LidarConfig(noise=values["lidar_noise"], dropout_prob=values["lidar_dropout"])
    )
    sim = Simulator(
        world,
        seed=values["seed"],
        lidar=lidar,
        compass=CompassConfig(values["compass_noise_deg"]),
        goal_bearing_deg=values["goal_bearing_deg"],
    )
    start = all_or_none(values, "start_x", "start_y", "start_yaw")
    if start is not None and values["random_start"]:
        raise ParameterError("parameters start_x/y/yaw and random_start exclude each other")
    try:
        if start is not None:
            sim.reset(Pose(*start))
        elif values["random_start"]:
            sim.reset()
    except ValueError as exc:
        raise ParameterError(f"start pose: {exc}") from None
    return VelocityBase(sim, values["cmd_timeout_s"]), layout


class SimClock:
    """Simulated time: ``real_time_factor`` seconds per wall-clock second from the start."""

    def __init__(self, real_time_factor: float) -> None:
        self.factor = real_time_factor
        self._wall0_ns = time.time_ns()

    def now(self) -> float:
        return self.at(time.time_ns())

    def at(self, wall_ns: int) -> float:
        """The simulated time of a system-clock instant (a message's publication)."""
        return (wall_ns - self._wall0_ns) * 1e-9 * self.factor


class StepClock:
    """Lockstep time: whole steps of ``1 / rate_hz`` seconds, counted in nanoseconds."""

    def __init__(self, rate_hz: float) -> None:
        self.step_ns = int(round(1e9 / rate_hz))
        self.now_ns = 0

    def now(self) -> float:
        return self.now_ns * 1e-9

    def at(self, wall_ns: int) -> float:
        """Time stands still between steps: whenever a message was sent, it is now."""
        return self.now()

    def step(self) -> None:
        self.now_ns += self.step_ns


class Due:
    """When each sensor is next due, for lockstep runs: every ``1 / rate`` seconds."""

    def __init__(self, rates_hz: dict[str, float]) -> None:
        self.period_ns = {name: int(round(1e9 / rate)) for name, rate in rates_hz.items()}
        self._next = dict.fromkeys(rates_hz, 0)

    def take(self, now_ns: int) -> set[str]:
        """The sensors due at ``now_ns``; each is then due again one period later."""
        due = {name for name, t in self._next.items() if now_ns >= t}
        for name in due:
            self._next[name] += self.period_ns[name] * max(
                1, (now_ns - self._next[name]) // self.period_ns[name] + 1
            )
        return due


def make_node() -> Any:
    """The rclpy node (built here so that importing this module needs no ROS)."""
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    from rclpy.logging import LoggingSeverity
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import Imu, LaserScan
    from std_msgs.msg import Bool

    from selfnav.ros.graph import declare

    class SimNode(Node):  # type: ignore[misc]
        def __init__(self) -> None:
            super().__init__(NODE_NAME)
            values = declare(self, SIM_PARAMS)
            self.base, self.layout = base_from_params(values)
            self.scan_time = 1.0 / values["scan_rate_hz"]
            self.compass_sigma = math.radians(values["compass_noise_deg"])
            self.pub_scan = self.create_publisher(LaserScan, "scan", 10)
            self.pub_imu = self.create_publisher(Imu, "imu", 10)
            self.pub_odom = self.create_publisher(Odometry, "odom", 10)
            self.pub_bumper = self.create_publisher(Bool, "bumper", 10)
            self.pub_clock = self.create_publisher(Clock, "/clock", 10)
            self.create_subscription(Twist, "cmd_vel", self._cmd_vel, 10)
            rates = {
                "scan": values["scan_rate_hz"],
                "imu": values["imu_rate_hz"],
                "odom": values["odom_rate_hz"],
            }
            self.lockstep = values["lockstep"]
            if self.lockstep:
                self.sim_clock: SimClock | StepClock = StepClock(values["clock_rate_hz"])
                self._due = Due(rates)
                self._timeout_s = values["lockstep_timeout_s"]
                self._awaiting: float | None = None
                self._phase = "clock"
                self._unanswered = self._unawaited = 0
                self.create_timer(min(0.05, self._timeout_s / 4), self._lockstep_watchdog)
                pace = "lockstep"
            else:
                factor = values["real_time_factor"]
                self.sim_clock = SimClock(factor)
                for rate, callback in (
                    (values["clock_rate_hz"], self._publish_clock),
                    (rates["scan"], self._publish_scan),
                    (rates["imu"], self._publish_imu),
                    (rates["odom"], self._publish_odom),
                ):
                    self.create_timer(1.0 / (rate * factor), callback)
                pace = f"{factor:g}x real time"
            self._contacts = 0
            self._arrived = False
            p = self.base.state.pose
            self.get_logger().info(
                f"robot at ({p.x:.3f}, {p.y:.3f}, yaw {p.yaw:.3f}) in a "
                f"{self.base.sim.world.width:g} x {self.base.sim.world.length:g} m world; "
                f"{self.layout.beams}-beam scans; {pace}"
            )
            if self.lockstep:
                self._publish_clock()  # step 0; the watchdog steps on until someone answers
                self._awaiting = time.monotonic()

        # -- state -------------------------------------------------------------
        def _advance(self) -> BaseState:
            state = self.base.advance(self.sim_clock.now())
            if state.contacts > self._contacts:
                self._contacts = state.contacts
                self.get_logger().warning(
                    f"bumper contact at ({state.pose.x:.3f}, {state.pose.y:.3f}), "
                    f"t={state.time_s:.2f} s; stopped"
                )
                self._publish_bumper(state)
            if not self._arrived and self.base.at_goal():
                self._arrived = True
                self.get_logger().info(
                    f"reached the goal end at t={state.time_s:.2f} s after "
                    f"{state.distance_m:.2f} m, {state.contacts} contacts"
                )
            return state

        def _cmd_vel(self, msg: Any, info: Any) -> None:
            # from when it was sent (DDS's source timestamp): the simulator's own delay in
            # taking it does not bend the path; at most cmd_timeout_s back (clock skew)
            now = self.sim_clock.now()
            sent = self.sim_clock.at(int(info["source_timestamp"]))
            at = min(now, max(sent, now - self.base.cmd_timeout_s))
            if self.get_logger().is_enabled_for(LoggingSeverity.DEBUG):
                self.get_logger().debug(
                    f"cmd_vel ({msg.linear.x:.4f}, {msg.angular.z:.4f}) sent at t={at:.3f} s"
                )
            try:
                self.base.command(msg.linear.x, msg.angular.z, at)
            except ValueError as exc:
                self.base.command(0.0, 0.0, self.sim_clock.now())
                self.get_logger().warning(f"refused cmd_vel: {exc}; stopping")
            self._advance()
            if self.lockstep:
                if self._awaiting is None:
                    self._unawaited += 1
                else:
                    self._awaiting = None
                    self._lockstep_run()

        # -- lockstep ----------------------------------------------------------
        def _lockstep_run(self) -> None:
            """Publish up to the next message that needs an answer: after an answered
            /clock step the readings due (a scan waits for its answer), then a step."""
            assert isinstance(self.sim_clock, StepClock)
            if self._phase == "clock":
                self._phase = "sensors"
                due = self._due.take(self.sim_clock.now_ns)
                if "imu" in due or "scan" in due:
                    self._publish_imu()  # the heading before the scan it goes with
                if "odom" in due:
                    self._publish_odom()
                if "scan" in due:
                    self._publish_scan()
                    self._awaiting = time.monotonic()
                    return
            self._phase = "clock"
            self.sim_clock.step()
            self._publish_clock()
            self._awaiting = time.monotonic()

        def _lockstep_watchdog(self) -> None:
            if self._awaiting is not None and time.monotonic() - self._awaiting > self._timeout_s:
                if self._unanswered == 0:
                    self.get_logger().info(
                        f"lockstep: no cmd_vel within {self._timeout_s:g} s; stepping on "
                        "without one until a controller answers"
                    )
                self._unanswered += 1
                self._awaiting = None
                self._lockstep_run()

        # -- outputs -----------------------------------------------------------
        def _publish_clock(self) -> None:
            self.pub_clock.publish(Clock(clock=time_msg(self.sim_clock.now())))

        def _header(self, msg: Any, state: BaseState, frame: str) -> None:
            msg.header.stamp = time_msg(state.time_s)
            msg.header.frame_id = frame

        def _publish_scan(self) -> None:
            state = self._advance()
            ranges = self.base.scan(self.layout.centre)
            cfg = self.base.sim.lidar.config
            msg = LaserScan()
            self._header(msg, state, LASER_FRAME)
            msg.angle_min = self.layout.angle_min
            msg.angle_max = self.layout.angle_max
            msg.angle_increment = self.layout.angle_increment
            msg.scan_time = self.scan_time
            msg.range_min, msg.range_max = cfg.min_range_m, cfg.max_range_m
            msg.ranges = array.array("f", ranges.astype(np.float32).tobytes())
            self.pub_scan.publish(msg)

        def _publish_imu(self) -> None:
            state = self._advance()
            msg = Imu()
            self._header(msg, state, BASE_FRAME)
            q = msg.orientation
            q.x, q.y, q.z, q.w = yaw_quaternion(bearing_to_yaw(self.base.bearing_deg()))
            variance = max(self.compass_sigma**2, 1e-6)
            msg.orientation_covariance = [1e-6, 0.0, 0.0, 0.0, 1e-6, 0.0, 0.0, 0.0, variance]
            msg.angular_velocity.z = state.angular
            msg.linear_acceleration_covariance[0] = -1.0  # not measured
            self.pub_imu.publish(msg)

        def _publish_odom(self) -> None:
            state = self._advance()
            msg = Odometry()
            self._header(msg, state, ODOM_FRAME)
            msg.child_frame_id = BASE_FRAME
            pose = msg.pose.pose
            pose.position.x, pose.position.y = state.pose.x, state.pose.y
            o = pose.orientation
            o.x, o.y, o.z, o.w = yaw_quaternion(state.pose.yaw)
            msg.twist.twist.linear.x, msg.twist.twist.angular.z = state.linear, state.angular
            self.pub_odom.publish(msg)
            self._publish_bumper(state)

        def _publish_bumper(self, state: BaseState) -> None:
            self.pub_bumper.publish(Bool(data=state.in_contact))

        def on_shutdown(self) -> None:
            state = self._advance()
            lockstep = (
                f"; lockstep: {self._unanswered} steps without an answer, "
                f"{self._unawaited} answers not waited for"
                if self.lockstep
                else ""
            )
            self.get_logger().info(
                f"stopping after {state.time_s:.1f} s simulated: {state.distance_m:.2f} m "
                f"driven, {state.contacts} contacts{lockstep}"
            )

    return SimNode()


def main(argv: list[str] | None = None) -> int:
    """``selfnav-ros-sim [--ros-args ...]``."""
    if not have_rclpy():
        print(f"selfnav-ros-sim {INSTALL_HINT}", file=sys.stderr)
        return 2
    return run_node(NODE_NAME, make_node, argv)


if __name__ == "__main__":
    sys.exit(main())
