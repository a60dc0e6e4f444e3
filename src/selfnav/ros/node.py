"""``selfnav-ros``: the thin rclpy node around :class:`selfnav.ros.navigator.Navigator`.

Subscribes ``scan`` (sensor_msgs/LaserScan), ``imu`` (sensor_msgs/Imu) or
``compass`` (std_msgs/Float64, degrees clockwise from north), optionally
``position`` (geometry_msgs/PointStamped) for a goal point; publishes
``cmd_vel`` (geometry_msgs/Twist) at ``rate_hz``. rclpy comes from the user's
ROS 2 install (source its setup script first); nothing else imports this module.

    selfnav-ros --ros-args -p controller:=model.onnx -p goal_bearing_deg:=0.0

``controller`` is anything ``selfnav.load_controller`` takes (default ``greedy``); an
exported ``.onnx`` model needs only numpy and onnxruntime on the robot.
"""

from __future__ import annotations

import sys
from typing import Any


def _stamp_s(msg: Any, fallback: float) -> float:
    stamp = getattr(getattr(msg, "header", None), "stamp", None)
    if stamp is None or (stamp.sec == 0 and stamp.nanosec == 0):
        return fallback
    return stamp.sec + stamp.nanosec * 1e-9


def main(argv: list[str] | None = None) -> int:  # pragma: no cover - needs a ROS 2 install
    try:
        import rclpy
        from geometry_msgs.msg import PointStamped, Twist
        from rclpy.node import Node
        from sensor_msgs.msg import Imu, LaserScan
        from std_msgs.msg import Float64
    except ImportError:
        print(
            "selfnav-ros needs ROS 2's rclpy: source your ROS 2 setup (e.g. "
            "/opt/ros/humble/setup.bash) in this shell first",
            file=sys.stderr,
        )
        return 2

    from selfnav.controllers.registry import load_controller
    from selfnav.ros.navigator import Navigator, NavigatorConfig

    class SelfnavNode(Node):  # type: ignore[misc]
        def __init__(self) -> None:
            super().__init__("selfnav")
            p = self.declare_parameter
            controller_name = p("controller", "greedy").value
            goal_x, goal_y = p("goal_x", float("nan")).value, p("goal_y", float("nan")).value
            goal = None if goal_x != goal_x or goal_y != goal_y else (goal_x, goal_y)
            config = NavigatorConfig(
                max_age_s=p("max_age_s", 0.5).value,
                goal_bearing_deg=p("goal_bearing_deg", 0.0).value,
                goal_point=goal,
                goal_tolerance_m=p("goal_tolerance_m", 0.5).value,
            )
            controller = load_controller(controller_name)
            self.nav = Navigator(controller, config, log=self.get_logger().info)
            self.pub = self.create_publisher(Twist, "cmd_vel", 10)
            self.create_subscription(LaserScan, "scan", self._scan, 10)
            if p("heading_source", "imu").value == "imu":
                self.create_subscription(Imu, "imu", self._imu, 10)
            else:
                self.create_subscription(Float64, "compass", self._compass, 10)
            self.create_subscription(PointStamped, "position", self._position, 10)
            self.create_timer(1.0 / p("rate_hz", 20.0).value, self._tick)

        def _now(self) -> float:
            return self.get_clock().now().nanoseconds * 1e-9

        def _scan(self, msg: Any) -> None:
            self.nav.on_scan(msg, _stamp_s(msg, self._now()))

        def _imu(self, msg: Any) -> None:
            self.nav.on_imu(msg, _stamp_s(msg, self._now()))

        def _compass(self, msg: Any) -> None:
            self.nav.on_bearing(float(msg.data), self._now())

        def _position(self, msg: Any) -> None:
            self.nav.on_position(msg.point.x, msg.point.y, _stamp_s(msg, self._now()))

        def _tick(self) -> None:
            cmd = self.nav.tick(self._now())
            out = Twist()
            out.linear.x, out.angular.z = cmd.linear_x, cmd.angular_z
            self.pub.publish(out)

    rclpy.init(args=argv)
    node = SelfnavNode()
    try:
        rclpy.spin(node)
    except KeyboardInterrupt:
        pass
    finally:
        node.pub.publish(Twist())  # leave the robot stopped
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
