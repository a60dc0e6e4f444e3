"""Benchmarks of the ROS 2 nodes (issue 11) on a real DDS graph on this machine.

* decision latency of ``selfnav-ros``: from a scan received to its Twist published,
  as the node logs it at debug level, and the round trip a probe sees on the wire
  (scan published -> Twist received); median and p99 over ``--decisions`` scenes
  from the default arena;
* the closed loop: ``selfnav-ros-sim`` (lockstep) and ``selfnav-ros`` with VFH from
  the start zone to the goal end of the default arena, wall and simulated time.

The probe owns the clock (``use_sim_time``): it steps /clock past each move's end, so
a decision every few milliseconds needs no 3.2 s moves. Run::

    python benchmarks/bench_ros.py [--decisions 500] [--controller vfh] [--no-closed-loop]
"""

from __future__ import annotations

import argparse
import array
import math
import os
import random
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from selfnav import Pose, Simulator, World
from selfnav.ros.heading import quaternion_yaw, yaw_quaternion
from selfnav.sim.lidar import LidarConfig

LATENCY = re.compile(r"decision \w+: ([\d.]+) ms from scan received")


def start(module: str, log: Path, *params: str) -> subprocess.Popen:
    args = [sys.executable, "-m", f"selfnav.ros.{module}", "--ros-args"]
    for p in params:
        args += ["-p", p]
    if module == "node":
        args += ["--log-level", "selfnav:=debug"]
    return subprocess.Popen(args, stdout=log.open("w"), stderr=subprocess.STDOUT)


def stop(proc: subprocess.Popen) -> None:
    proc.send_signal(signal.SIGINT)
    proc.wait(20)


def scenes(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Scans and bearings at ``n`` random free poses of the default arena."""
    world = World.generate(seed=0)
    rng = np.random.default_rng(seed)
    poses = []
    while len(poses) < n:
        p = rng.uniform([0, 0, -math.pi], [world.width, world.length, math.pi])
        if world.is_free(p[:2], 0.35):
            poses.append(p)
    poses = np.array(poses)
    return Simulator(world, seed=seed).scan_many(poses), poses[:, 2]


def percentiles(values: list[float]) -> str:
    a = np.array(values)
    return f"median {np.median(a):.3f} ms, p99 {np.percentile(a, 99):.3f} ms (n={len(a)})"


def latency(controller: str, n: int, workdir: Path) -> None:
    import rclpy
    from geometry_msgs.msg import Twist
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import Imu, LaserScan

    ranges, yaws = scenes(n)
    lidar = LidarConfig()
    log = workdir / "nav.log"
    nav = start("node", log, f"controller:={controller}", "use_sim_time:=true")
    rclpy.init()
    probe = rclpy.create_node("bench_probe")
    pub_clock = probe.create_publisher(Clock, "/clock", 10)
    pub_scan = probe.create_publisher(LaserScan, "scan", 10)
    pub_imu = probe.create_publisher(Imu, "imu", 10)
    heard: list[tuple[float, float]] = []
    probe.create_subscription(
        Twist, "cmd_vel", lambda m: heard.append((time.perf_counter(), m.linear.x)), 10
    )

    def spin_until(done, timeout: float) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end and not done():
            rclpy.spin_once(probe, timeout_sec=0.005)
        return done()

    def stamp(msg, t: float) -> None:
        msg.header.stamp.sec, msg.header.stamp.nanosec = int(t), int(round((t % 1) * 1e9))

    round_trips: list[float] = []
    missed = 0
    t = 10.0
    try:
        for i in range(-20, n):  # the first 20 warm up (discovery, first decisions)
            t += 4.0  # past the last move's end
            clock = Clock()
            clock.clock.sec, clock.clock.nanosec = int(t), 0
            pub_clock.publish(clock)
            count = len(heard)
            if not spin_until(lambda c=count: len(heard) > c and heard[-1][1] == 0.0, 2.0):
                missed += 1
                continue
            imu = Imu()
            stamp(imu, t)
            q = imu.orientation
            q.x, q.y, q.z, q.w = yaw_quaternion(float(yaws[i % n]))
            pub_imu.publish(imu)
            probe_spin = time.perf_counter()
            while time.perf_counter() - probe_spin < 0.005:
                rclpy.spin_once(probe, timeout_sec=0.001)
            scan = LaserScan()
            stamp(scan, t)
            scan.angle_min, scan.angle_increment = lidar.angle_min, lidar.angle_increment
            scan.angle_max = lidar.angle_min + (lidar.beams - 1) * lidar.angle_increment
            scan.range_min, scan.range_max = lidar.min_range_m, lidar.max_range_m
            scan.ranges = array.array("f", ranges[i % n].astype(np.float32).tobytes())
            count = len(heard)
            sent = time.perf_counter()
            pub_scan.publish(scan)
            moving = lambda c=count: any(v != 0.0 for _, v in heard[c:])  # noqa: E731
            if not spin_until(moving, 2.0):
                missed += 1
            elif i >= 0:
                first = next(when for when, v in heard[count:] if v != 0.0)
                round_trips.append((first - sent) * 1e3)
    finally:
        probe.destroy_node()
        rclpy.shutdown()
        stop(nav)
    logged = [float(m) for m in LATENCY.findall(log.read_text())][20:]
    print(f"controller {controller}, {n} decisions ({missed} scenes got no answer in 2 s)")
    print(f"  node (scan received -> cmd_vel published): {percentiles(logged)}")
    print(f"  wire (scan published -> Twist received):   {percentiles(round_trips)}")


def closed_loop(workdir: Path) -> None:
    import rclpy
    from nav_msgs.msg import Odometry

    at_goal = Simulator(World.generate(seed=0), seed=0).at_goal
    hz = "5.0"
    steps = (f"{p}:={hz}" for p in ("clock_rate_hz", "scan_rate_hz", "imu_rate_hz", "odom_rate_hz"))
    t0 = time.monotonic()
    sim = start("sim_node", workdir / "sim.log", "lockstep:=true", *steps)
    nav = start(
        "node", workdir / "loop.log", "controller:=vfh", "use_sim_time:=true", f"rate_hz:={hz}"
    )
    rclpy.init()
    probe = rclpy.create_node("bench_referee")
    last: list = [None]

    def on_odom(msg) -> None:
        last[0] = msg

    def arrived() -> bool:
        if last[0] is None:
            return False
        p, q = last[0].pose.pose.position, last[0].pose.pose.orientation
        return at_goal(Pose(p.x, p.y, quaternion_yaw(q.x, q.y, q.z, q.w)))

    probe.create_subscription(Odometry, "odom", on_odom, 10)
    try:
        while not arrived() and time.monotonic() - t0 < 300:
            rclpy.spin_once(probe, timeout_sec=0.05)
        wall = time.monotonic() - t0
    finally:
        probe.destroy_node()
        rclpy.shutdown()
        stop(nav)
        stop(sim)
    stamp = last[0].header.stamp
    print(
        f"closed loop, VFH, default arena (lockstep): goal end after "
        f"{stamp.sec + stamp.nanosec * 1e-9:.1f} s simulated in {wall:.1f} s wall time "
        "(starting both processes included)"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--decisions", type=int, default=500)
    parser.add_argument("--controller", default="vfh")
    parser.add_argument("--no-closed-loop", action="store_true")
    args = parser.parse_args()
    os.environ.setdefault("ROS_DOMAIN_ID", str(random.SystemRandom().randint(1, 100)))
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    with tempfile.TemporaryDirectory() as tmp:
        latency(args.controller, args.decisions, Path(tmp))
        if not args.no_closed_loop:
            closed_loop(Path(tmp))


if __name__ == "__main__":
    main()
