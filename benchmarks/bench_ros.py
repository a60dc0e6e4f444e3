"""Benchmarks of the ROS 2 nodes (issue 11) on a real DDS graph on this machine.

Runs the closed loop the tests run: ``selfnav-ros-sim`` in lockstep and ``selfnav-ros``
as two processes, from the start zone to the goal end of the default arena, and
measures

* the node's decision latency, scan received -> cmd_vel published, as the node logs it
  at debug level;
* the same on the wire: the decision Twist's publication time minus its scan's, both
  as DDS carries them (the source timestamps), so it includes the scan's delivery to
  the node and rclpy's message conversion;
* the run's wall and simulated time.

Run::

    python benchmarks/bench_ros.py [--runs 2] [--controller vfh|MODEL.onnx]
"""

from __future__ import annotations

import argparse
import itertools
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
from selfnav.ros.heading import quaternion_yaw

LATENCY = re.compile(r"decision \w+: ([\d.]+) ms from scan received")
STEP_HZ = "5.0"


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


def run(controller: str, workdir: Path) -> tuple[list[float], list[float], float, float]:
    """One closed-loop run: node latencies, wire latencies (ms), simulated and wall time."""
    import rclpy
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import LaserScan

    at_goal = Simulator(World.generate(seed=0), seed=0).at_goal
    rates = ("clock_rate_hz", "scan_rate_hz", "imu_rate_hz", "odom_rate_hz")
    t0 = time.monotonic()
    sim = start(
        "sim_node", workdir / "sim.log", "lockstep:=true", *(f"{r}:={STEP_HZ}" for r in rates)
    )
    log = workdir / "nav.log"
    nav = start(
        "node", log, f"controller:={controller}", "use_sim_time:=true", f"rate_hz:={STEP_HZ}"
    )
    rclpy.init()
    probe = rclpy.create_node("bench_referee")
    deep = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)
    scans: list[int] = []
    cmds: list[tuple[int, float]] = []
    last: list = [None]
    probe.create_subscription(
        LaserScan, "scan", lambda m, i: scans.append(i["source_timestamp"]), deep
    )
    probe.create_subscription(
        Twist, "cmd_vel", lambda m, i: cmds.append((i["source_timestamp"], m.linear.x)), deep
    )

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
    scan_times = np.array(sorted(scans))
    wire = []
    for (_, before), (sent, after) in itertools.pairwise(cmds):
        if before == 0.0 and after != 0.0:  # a decision: the Twist after a stop
            k = np.searchsorted(scan_times, sent) - 1  # the scan it answered
            if k >= 0:
                wire.append((sent - scan_times[k]) * 1e-6)
    node = [float(m) for m in LATENCY.findall(log.read_text())]
    return node, wire, stamp.sec + stamp.nanosec * 1e-9, wall


def summary(values: list[float]) -> str:
    a = np.array(values)
    return f"median {np.median(a):.3f} ms, p99 {np.percentile(a, 99):.3f} ms (n={len(a)})"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=2)
    parser.add_argument("--controller", default="vfh")
    args = parser.parse_args()
    os.environ.setdefault("ROS_DOMAIN_ID", str(random.SystemRandom().randint(1, 100)))
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    node_ms: list[float] = []
    wire_ms: list[float] = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.runs):
            node, wire, sim_s, wall_s = run(args.controller, Path(tmp))
            node_ms += node
            wire_ms += wire
            print(
                f"run {i + 1}: goal end after {sim_s:.1f} s simulated in {wall_s:.1f} s "
                f"wall time (starting both processes included), {len(node)} decisions"
            )
    print(f"controller {args.controller}, decision latency over {args.runs} runs:")
    print(f"  node (scan received -> cmd_vel published):  {summary(node_ms)}")
    print(f"  wire (scan published -> cmd_vel published): {summary(wire_ms)}")


if __name__ == "__main__":
    main()
