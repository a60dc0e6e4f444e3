"""``selfnav-ros``: the thin rclpy node around :class:`selfnav.ros.navigator.Navigator`.

Subscribes ``scan`` (sensor_msgs/LaserScan), ``imu`` (sensor_msgs/Imu) or
``compass`` (std_msgs/Float64, degrees clockwise from north), and ``position``
(geometry_msgs/PointStamped) for a goal point, all with the sensor-data QoS
profile, so reliable and best-effort publishers are both heard; publishes
``cmd_vel`` (geometry_msgs/Twist, reliable) at ``rate_hz`` and as soon as a fresh
scan allows a decision.

    selfnav-ros --ros-args -p controller:=model.onnx -p goal_bearing_deg:=0.0

Parameters are in :data:`selfnav.ros.params.NAVIGATOR_PARAMS`; a bad one is one
logged error and exit status 2. SIGINT or SIGTERM publishes a zero Twist, then
exits 0. ``--log-level debug`` logs each decision's latency (scan received to
cmd_vel published).
"""

from __future__ import annotations

import sys
import time
from typing import Any

from selfnav.ros.graph import INSTALL_HINT, have_rclpy, run_node, sensor_qos, stamp_s
from selfnav.ros.navigator import Navigator, NavigatorConfig, Twist
from selfnav.ros.params import NAVIGATOR_PARAMS, all_or_none

NODE_NAME = "selfnav"


def navigator_config(values: dict[str, Any]) -> NavigatorConfig:
    """The navigator's settings from checked parameter values."""
    goal = all_or_none(values, "goal_x", "goal_y")
    return NavigatorConfig(
        max_age_s=values["max_age_s"],
        goal_bearing_deg=values["goal_bearing_deg"],
        goal_point=None if goal is None else (float(goal[0]), float(goal[1])),
        goal_tolerance_m=values["goal_tolerance_m"],
    )


def make_node() -> Any:
    """The rclpy node (built here so that importing this module needs no ROS)."""
    from geometry_msgs.msg import PointStamped
    from geometry_msgs.msg import Twist as TwistMsg
    from rclpy.duration import Duration
    from rclpy.node import Node
    from sensor_msgs.msg import Imu, LaserScan
    from std_msgs.msg import Float64

    from selfnav.ros.graph import declare

    class NavigatorNode(Node):  # type: ignore[misc]
        def __init__(self) -> None:
            super().__init__(NODE_NAME)
            values = declare(self, NAVIGATOR_PARAMS)
            config = navigator_config(values)
            from selfnav.controllers.registry import load_controller

            controller = load_controller(values["controller"])
            self.nav = Navigator(controller, config, log=self._log_info)
            self.pub = self.create_publisher(TwistMsg, "cmd_vel", 10)
            qos = sensor_qos()
            # the heading first: of a heading and a scan waiting together, the heading is
            # taken first, so a decision uses the heading sent with its scan
            if values["heading_source"] == "imu":
                self.create_subscription(Imu, "imu", self._imu, qos)
            else:
                self.create_subscription(Float64, "compass", self._compass, qos)
            self.create_subscription(LaserScan, "scan", self._scan, qos)
            self.create_subscription(PointStamped, "position", self._position, qos)
            self._last_timer_ns = -1
            self.create_timer(1.0 / values["rate_hz"], self._timer_tick)
            period = config.robot.decision_period_s
            self._move_timer = self.create_timer(period, self._end_move)
            self._move_timer.cancel()
            self.get_logger().info(
                f"driving with {values['controller']} on bearing {config.goal_bearing_deg} deg"
                + ("" if config.goal_point is None else f" to the point {config.goal_point}")
            )

        def _now(self) -> float:
            return self.get_clock().now().nanoseconds * 1e-9

        def _log_info(self, line: str) -> None:
            self.get_logger().info(line)

        def _publish(self, cmd: Twist) -> None:
            out = TwistMsg()
            out.linear.x, out.angular.z = cmd.linear_x, cmd.angular_z
            self.pub.publish(out)

        def _scan(self, msg: Any) -> None:
            """Every scan is answered at once: a decision when it allows one."""
            received = time.perf_counter()
            self.nav.on_scan(msg, stamp_s(msg, self._now()))
            self._tick(received)

        def _timer_tick(self) -> None:
            """The periodic command, and the end of a move: one message per clock instant."""
            now_ns = self.get_clock().now().nanoseconds
            if now_ns != self._last_timer_ns:
                self._last_timer_ns = now_ns
                self._tick()

        def _tick(self, received: float | None = None) -> None:
            before = self.nav.decisions
            self._publish(self.nav.tick(self._now()))
            if self.nav.decisions == before or self.nav.last_decision is None:
                return
            self._move_timer.reset()  # the move ends on time, not at a later periodic tick
            if received is not None:
                latency_ms = (time.perf_counter() - received) * 1e3
                self.get_logger().debug(
                    f"decision {self.nav.last_decision.name}: {latency_ms:.3f} ms "
                    "from scan received to cmd_vel published"
                )

        def _end_move(self) -> None:
            self._move_timer.cancel()
            self._timer_tick()

        def _imu(self, msg: Any) -> None:
            self.nav.on_imu(msg, stamp_s(msg, self._now()))

        def _compass(self, msg: Any) -> None:
            self.nav.on_bearing(float(msg.data), self._now())

        def _position(self, msg: Any) -> None:
            self.nav.on_position(msg.point.x, msg.point.y, stamp_s(msg, self._now()))

        def on_shutdown(self) -> None:
            """Leave the robot stopped: a zero Twist, delivered before the context goes."""
            self._publish(Twist())
            self.pub.wait_for_all_acked(Duration(seconds=1.0))
            self.get_logger().info("shutting down: published a zero Twist on cmd_vel")

    return NavigatorNode()


def main(argv: list[str] | None = None) -> int:
    """``selfnav-ros [--ros-args ...]``."""
    if not have_rclpy():
        print(f"selfnav-ros {INSTALL_HINT}", file=sys.stderr)
        return 2
    return run_node(NODE_NAME, make_node, argv)


if __name__ == "__main__":
    sys.exit(main())
