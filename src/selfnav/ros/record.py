"""``selfnav-ros-record``: record a live run as a rosbag2 that ``selfnav bag import`` reads.

Subscribes ``scan``, ``imu``, ``cmd_vel`` and ``odom`` (best effort, so any publisher
is heard) and writes each message serialized as on the wire, at its publication
time (the publisher's wall clock, which DDS carries with every message): the bag
keeps the order in which things happened across nodes, whichever message this
node happened to take first. ``selfnav bag import BAG --out DATA`` then turns the
driven moves into records, closing the loop from a ROS robot back to training data.

    selfnav-ros-record --ros-args -p out:=run1
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from selfnav.ros.graph import INSTALL_HINT, have_rclpy, run_node
from selfnav.ros.params import RECORDER_PARAMS, ParameterError

NODE_NAME = "selfnav_record"
#: Recorded topics and their types (relative names, resolved in the node's namespace).
TOPICS = {
    "odom": "nav_msgs/msg/Odometry",
    "imu": "sensor_msgs/msg/Imu",
    "scan": "sensor_msgs/msg/LaserScan",
    "cmd_vel": "geometry_msgs/msg/Twist",
}


def open_writer(out: str, storage: str) -> Any:
    """An open rosbags writer for a new bag directory ``out``."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    if not out:
        raise ParameterError("parameter out must name the bag directory to create")
    if Path(out).exists():
        raise ParameterError(f"parameter out: {out} exists already; choose a new bag directory")
    plugin = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}[storage]
    writer = Writer(Path(out), version=9, storage_plugin=plugin)
    writer.open()
    return writer


def make_node() -> Any:
    """The rclpy node (built here so that importing this module needs no ROS)."""
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Imu, LaserScan

    from selfnav.ros import messages
    from selfnav.ros.graph import declare

    classes = {"scan": LaserScan, "imu": Imu, "cmd_vel": Twist, "odom": Odometry}

    class RecorderNode(Node):  # type: ignore[misc]
        def __init__(self) -> None:
            super().__init__(NODE_NAME)
            values = declare(self, RECORDER_PARAMS)
            self.out = values["out"]
            self.writer = open_writer(self.out, values["storage"])
            self.count = 0
            # best effort (so any publisher is heard) with a deep queue, so a busy moment
            # of the writer loses nothing
            qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)
            for topic, msgtype in TOPICS.items():
                name = self.resolve_topic_name(topic)
                conn = self.writer.add_connection(name, msgtype, typestore=messages.typestore())
                self.create_subscription(
                    classes[topic], topic, self._writer_for(conn), qos, raw=True
                )
            self.get_logger().info(f"recording {', '.join(TOPICS)} into {self.out}")

        def _writer_for(self, conn: Any) -> Any:
            def write(raw: bytes, info: Any) -> None:
                self.writer.write(conn, int(info["source_timestamp"]), raw)
                self.count += 1

            return write

        def on_shutdown(self) -> None:
            self.writer.close()
            self.get_logger().info(f"wrote {self.out}: {self.count} messages")

    return RecorderNode()


def main(argv: list[str] | None = None) -> int:
    """``selfnav-ros-record --ros-args -p out:=BAG``."""
    if not have_rclpy():
        print(f"selfnav-ros-record {INSTALL_HINT}", file=sys.stderr)
        return 2
    return run_node(NODE_NAME, make_node, argv)


if __name__ == "__main__":
    sys.exit(main())
