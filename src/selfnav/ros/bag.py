"""rosbag2 files (MCAP or SQLite 3) through the ``rosbags`` library: no ROS install needed.

Export writes a simulated run as a real robot would have recorded it:
``/scan`` (sensor_msgs/LaserScan), ``/imu`` (sensor_msgs/Imu, orientation only),
``/pose`` (geometry_msgs/PoseStamped), ``/cmd_vel`` (geometry_msgs/Twist, the
decision's command, then a stop) and ``/selfnav/decision`` (std_msgs/String).
Import reads scans, headings and driven commands back, so driving a real robot
by hand becomes a supervised dataset.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from selfnav.decision import Decision
from selfnav.evaluation.rollout import Trajectory
from selfnav.ros import messages
from selfnav.ros.heading import imu_bearing_deg, quaternion_yaw
from selfnav.ros.laserscan import ScanError, ScanGeometry, laserscan_to_ranges, scan_geometry
from selfnav.sim.kinematics import RobotConfig
from selfnav.sim.lidar import LidarConfig

Storage = Literal["mcap", "sqlite3"]
SCAN_TOPIC, IMU_TOPIC, POSE_TOPIC = "/scan", "/imu", "/pose"
#: Where a bag recorded from a live robot has its pose (nav_msgs/Odometry).
ODOM_TOPIC = "/odom"
CMD_TOPIC, DECISION_TOPIC = "/cmd_vel", "/selfnav/decision"
#: Time the robot stands still to scan between two moves, seconds (a URG scan: 0.1 s).
SCAN_PAUSE_S = 0.2


class BagError(ValueError):
    """A bag that lacks what is needed, or holds it inconsistently."""


def export_run(
    run: Trajectory,
    out: str | Path,
    storage: Storage = "mcap",
    lidar: LidarConfig | None = None,
    robot: RobotConfig | None = None,
) -> Path:
    """Write a run as a rosbag2 directory that Foxglove and ``ros2 bag play`` open."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    if len(run.scans) != len(run):
        raise ValueError("this run was recorded without scans; nothing to export")
    lidar, robot = lidar or LidarConfig(), robot or RobotConfig()
    ts = messages.typestore()
    t = ts.types
    plugin = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}[storage]
    out = Path(out)
    period_ns = int(round((run.decision_period_s + SCAN_PAUSE_S) * 1e9))
    move_ns = int(round(run.decision_period_s * 1e9))
    topics = {
        SCAN_TOPIC: "sensor_msgs/msg/LaserScan",
        IMU_TOPIC: "sensor_msgs/msg/Imu",
        POSE_TOPIC: "geometry_msgs/msg/PoseStamped",
        CMD_TOPIC: "geometry_msgs/msg/Twist",
        DECISION_TOPIC: "std_msgs/msg/String",
    }
    with Writer(out, version=9, storage_plugin=plugin) as writer:
        conn = {k: writer.add_connection(k, v, typestore=ts) for k, v in topics.items()}

        def put(topic: str, msg: Any, t_ns: int) -> None:
            writer.write(conn[topic], t_ns, ts.serialize_cdr(msg, msg.__msgtype__))

        stop = t["geometry_msgs/msg/Twist"](linear=messages.vector3(), angular=messages.vector3())
        for i in range(len(run)):
            t0 = i * period_ns + 1
            x, y, yaw = run.starts[i]
            scan = messages.laserscan(
                run.scans[i],
                lidar.angle_min,
                lidar.angle_increment,
                range_min=lidar.min_range_m,
                range_max=lidar.max_range_m,
                stamp_ns=t0,
            )
            put(SCAN_TOPIC, scan, t0)
            put(IMU_TOPIC, messages.imu(float(yaw), stamp_ns=t0), t0)
            point = t["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=0.0)
            pose = t["geometry_msgs/msg/Pose"](position=point, orientation=messages.quaternion(yaw))
            put(
                POSE_TOPIC,
                t["geometry_msgs/msg/PoseStamped"](header=messages.header(t0, "map"), pose=pose),
                t0,
            )
            decision = Decision(int(run.decisions[i]))
            put(DECISION_TOPIC, t["std_msgs/msg/String"](data=decision.name), t0 + 1000)
            v, w = robot.velocity(decision)
            go = t["geometry_msgs/msg/Twist"](
                linear=messages.vector3(x=v), angular=messages.vector3(z=w)
            )
            put(CMD_TOPIC, go, t0 + 2000)
            put(CMD_TOPIC, stop, t0 + 2000 + move_ns)
    return out


@dataclass(frozen=True)
class DrivenDecision:
    """One command a person drove, with what the robot sensed just before it."""

    stamp_ns: int
    ranges: NDArray[np.float64]
    bearing_deg: float
    decision: Decision
    x: float
    y: float
    yaw: float


def classify_twist(linear: float, angular: float, robot: RobotConfig) -> Decision | None:
    """The decision whose velocity is nearest a Twist's; None for a stop."""
    if abs(linear) < 1e-6 and abs(angular) < 1e-6:
        return None
    best, best_err = None, math.inf
    for decision in Decision:
        v, w = robot.velocity(decision)
        err = (linear - v) ** 2 / max(v * v, 1e-6) + (angular - w) ** 2 / max(
            max(abs(robot.velocity(d)[1]) for d in Decision) ** 2, 1e-6
        )
        if err < best_err:
            best, best_err = decision, err
    return best


def read_driven(
    bag: str | Path,
    lidar: LidarConfig | None = None,
    robot: RobotConfig | None = None,
    scan_topic: str = SCAN_TOPIC,
    imu_topic: str = IMU_TOPIC,
    cmd_topic: str = CMD_TOPIC,
    pose_topic: str = POSE_TOPIC,
) -> list[DrivenDecision]:
    """Each start of a driven move in a bag, with the latest scan and heading before it.

    Poses come from ``pose_topic`` (geometry_msgs/PoseStamped or nav_msgs/Odometry);
    a bag without it but with ``/odom`` (``selfnav-ros-record``'s) uses ``/odom``.

    Raises:
        BagError: the bag lacks a needed topic, or its scans change geometry.
    """
    from rosbags.highlevel import AnyReader, AnyReaderError

    lidar, robot = lidar or LidarConfig(), robot or RobotConfig()
    bag = Path(bag)
    if not bag.exists():
        raise BagError(f"{bag}: no such bag")
    found: list[DrivenDecision] = []
    try:
        reader = AnyReader([bag], default_typestore=messages.typestore())
        reader.open()
    except (AnyReaderError, OSError) as exc:
        raise BagError(f"{bag}: not a readable rosbag ({exc})") from None
    try:
        topics = {c.topic for c in reader.connections}
        missing = [name for name in (scan_topic, imu_topic, cmd_topic) if name not in topics]
        if missing:
            raise BagError(f"{bag}: missing topic(s) {missing}; it has {sorted(topics)}")
        if pose_topic not in topics and ODOM_TOPIC in topics:
            pose_topic = ODOM_TOPIC
        wanted = [
            c
            for c in reader.connections
            if c.topic in (scan_topic, imu_topic, cmd_topic, pose_topic)
        ]
        layout: ScanGeometry | None = None
        ranges = bearing = None
        pose = (math.nan, math.nan, math.nan)
        moving = False
        for conn, t_ns, raw in reader.messages(connections=wanted):
            msg: Any = reader.deserialize(raw, conn.msgtype)
            if conn.topic == scan_topic:
                try:
                    geometry = scan_geometry(msg)
                    if layout is None:
                        layout = geometry
                    elif not layout.same_layout(geometry):
                        raise BagError(
                            f"{bag}: LaserScan geometry changes at t={t_ns} ns "
                            f"({layout} then {geometry})"
                        )
                    ranges = laserscan_to_ranges(msg, lidar)
                except ScanError as exc:
                    raise BagError(f"{bag}: bad LaserScan at t={t_ns} ns: {exc}") from None
            elif conn.topic == imu_topic:
                try:
                    bearing = imu_bearing_deg(msg)
                except ValueError as exc:
                    raise BagError(f"{bag}: bad Imu at t={t_ns} ns: {exc}") from None
            elif conn.topic == pose_topic:
                pose_msg = msg.pose.pose if conn.msgtype == "nav_msgs/msg/Odometry" else msg.pose
                p, q = pose_msg.position, pose_msg.orientation
                pose = (float(p.x), float(p.y), quaternion_yaw(q.x, q.y, q.z, q.w))
            else:
                decision = classify_twist(float(msg.linear.x), float(msg.angular.z), robot)
                if decision is None:
                    moving = False
                elif not moving and ranges is not None and bearing is not None:
                    found.append(DrivenDecision(t_ns, ranges, bearing, decision, *pose))
                    moving = True
    finally:
        reader.close()
    if not found:
        raise BagError(f"{bag}: no driven commands with a scan and heading before them")
    return found


def import_bag(
    bag: str | Path,
    out: str | Path,
    goal_bearing_deg: float = 0.0,
    lidar: LidarConfig | None = None,
    robot: RobotConfig | None = None,
    **topics: str,
) -> Path:
    """Turn the driven moves in a bag into one shard of ``human`` records under ``out``.

    Bags without ``/pose`` give records at position (0, 0) with the heading's yaw.
    """
    from selfnav.data.dataset import append_shard
    from selfnav.data.records import decision_table
    from selfnav.frames import bearing_to_yaw

    driven = read_driven(bag, lidar, robot, **topics)
    n = len(driven)
    poses = np.array(
        [
            (
                d.x if math.isfinite(d.x) else 0.0,
                d.y if math.isfinite(d.y) else 0.0,
                d.yaw if math.isfinite(d.yaw) else bearing_to_yaw(d.bearing_deg),
            )
            for d in driven
        ]
    )
    table = decision_table(
        np.array([d.ranges for d in driven]),
        poses,
        [d.bearing_deg for d in driven],
        [int(d.decision) for d in driven],
        np.ones(n, dtype=bool),
        goal_bearing_deg=goal_bearing_deg,
        source="human",
        world_id=f"bag:{Path(bag).name}",
        seed=0,
        episodes=np.zeros(n, dtype=np.int64),
        steps=np.arange(n),
    )
    return append_shard(out, table, f"bag-{Path(bag).name}".replace(".", "-"))
