"""Running selfnav's ROS 2 nodes on a real DDS graph in tests.

Importing this module isolates the graph: a random ``ROS_DOMAIN_ID`` for this test
session and discovery on localhost only, so parallel runs and other programs on
the machine do not cross-talk. Then :func:`require_ros` decides what a missing
rclpy means: a clean skip on a developer's machine, a failure under CI (``CI``
set, as ``.ci/run`` runs) or with ``SELFNAV_REQUIRE_ROS=1``.

Nodes under test run as separate processes (:class:`NodeProcess`); the test talks
to them through a :class:`Probe`, an rclpy node in the test process.
"""

from __future__ import annotations

import array
import os
import random
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from selfnav.ros.graph import have_rclpy
from selfnav.ros.heading import quaternion_yaw

os.environ["ROS_DOMAIN_ID"] = str(random.SystemRandom().randint(1, 100))
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_LOCALHOST_ONLY", None)  # deprecated in Kilted; the range above says it
os.environ["RCUTILS_LOGGING_BUFFERED_STREAM"] = "0"


def _truthy(name: str) -> bool:
    return os.environ.get(name, "").strip().lower() not in ("", "0", "false", "no")


def require_ros() -> None:
    """Skip the calling test module without rclpy, or fail it where ROS is required."""
    if have_rclpy():
        return
    why = "rclpy is not installed (pip install -e '.[ros]' installs the ROS 2 Kilted wheels)"
    if _truthy("CI") or _truthy("SELFNAV_REQUIRE_ROS"):
        pytest.fail(f"{why}; CI and SELFNAV_REQUIRE_ROS=1 need the ROS tests", pytrace=False)
    pytest.skip(why, allow_module_level=True)


def _ros_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


class NodeProcess:
    """``python -m selfnav.ros.<module> --ros-args -p k:=v ...``, logging to a file."""

    def __init__(self, module: str, log: Path, **params: Any) -> None:
        args = [sys.executable, "-m", f"selfnav.ros.{module}", "--ros-args"]
        for name, value in params.items():
            args += ["-p", f"{name}:={_ros_value(value)}"]
        self.log_path = log
        self._log = open(log, "w")  # noqa: SIM115 - closed in wait()
        self.proc = subprocess.Popen(args, stdout=self._log, stderr=subprocess.STDOUT)

    def log(self) -> str:
        return self.log_path.read_text()

    def running(self) -> bool:
        return self.proc.poll() is None

    def wait(self, timeout: float = 20.0) -> int:
        try:
            return self.proc.wait(timeout)
        finally:
            self._log.close()

    def stop(self, sig: int = signal.SIGINT, timeout: float = 20.0) -> int:
        """Send ``sig`` and wait for the exit status (kill -9 after ``timeout``)."""
        if self.running():
            self.proc.send_signal(sig)
        try:
            return self.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
            raise

    def kill(self) -> None:
        """End it at once if it still runs (after a failed test)."""
        if self.running():
            self.proc.kill()
            self.proc.wait()
        self._log.close()

    def __enter__(self) -> NodeProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        self.kill()


def run_to_exit(module: str, log: Path, timeout: float = 30.0, **params: Any) -> int:
    """Run a node that is expected to exit by itself; its exit status."""
    with NodeProcess(module, log, **params) as node:
        return node.wait(timeout)


def rclpy_message(src: Any, cls: type) -> Any:
    """An rclpy message of class ``cls`` with the fields of a ``rosbags`` message ``src``
    (what :mod:`selfnav.ros.messages` builds), so tests build messages one way."""
    out = cls()
    for name, kind in cls.get_fields_and_field_types().items():
        value = getattr(src, name)
        current = getattr(out, name)
        if hasattr(current, "get_fields_and_field_types"):
            setattr(out, name, rclpy_message(value, type(current)))
        elif kind == "sequence<float>":
            setattr(out, name, array.array("f", np.asarray(value, dtype=np.float32).tobytes()))
        elif isinstance(value, np.ndarray):
            setattr(out, name, [float(v) for v in value])
        else:
            setattr(out, name, value)
    return out


class Probe:
    """An rclpy node in the test process: publish, listen, spin."""

    def __init__(self, name: str = "probe") -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.heard: dict[str, list[tuple[float, Any]]] = {}

    def listen(self, cls: type, topic: str, qos: Any = 10) -> list[tuple[float, Any]]:
        """Keep every message on ``topic`` as (monotonic receive time, message)."""
        heard = self.heard.setdefault(topic, [])
        self.node.create_subscription(
            cls, topic, lambda m: heard.append((time.monotonic(), m)), qos
        )
        return heard

    def listen_sent(self, cls: type, topic: str, qos: Any = 10) -> list[tuple[float, Any]]:
        """Keep every message on ``topic`` as (publication time, message): the source
        timestamp DDS carries, system clock seconds, free of this process's delays."""
        sent: list[tuple[float, Any]] = []
        self.node.create_subscription(
            cls, topic, lambda m, info: sent.append((info["source_timestamp"] * 1e-9, m)), qos
        )
        return sent

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=min(0.01, max(0.0, end - time.monotonic())))

    def spin_until(
        self, done: Callable[[], bool], timeout: float, every: Callable[[], None] | None = None
    ) -> bool:
        """Spin until ``done()``; call ``every()`` about each 0.1 s meanwhile; False on timeout."""
        end = time.monotonic() + timeout
        next_call = 0.0
        while time.monotonic() < end:
            if done():
                return True
            if every is not None and time.monotonic() >= next_call:
                every()
                next_call = time.monotonic() + 0.1
            self.executor.spin_once(timeout_sec=0.01)
        return done()

    def now_ns(self) -> int:
        return self.node.get_clock().now().nanoseconds

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()


def is_stop(twist: Any) -> bool:
    return twist.linear.x == 0.0 and twist.angular.z == 0.0


def odom_pose(msg: Any) -> tuple[float, float, float]:
    """(x, y, yaw) of a nav_msgs/Odometry."""
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    return p.x, p.y, quaternion_yaw(q.x, q.y, q.z, q.w)
