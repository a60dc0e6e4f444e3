"""The robot-side control loop, free of ROS: messages in, velocity commands out.

It runs the paper's cycle on a real robot: take a scan while stopped, decide,
drive the decision's arc (the simulator's linear and angular velocity) for one
decision period, stop, wait for a scan taken after the stop, and decide again.
It stops the robot whenever its inputs are missing, refused or stale, and at the
goal point.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from selfnav.controllers.base import Controller
from selfnav.decision import Decision
from selfnav.ros.heading import bearing_to_point_deg, imu_bearing_deg
from selfnav.ros.laserscan import ScanError, laserscan_to_ranges
from selfnav.sim.kinematics import RobotConfig
from selfnav.sim.lidar import LidarConfig


@dataclass(frozen=True)
class Twist:
    """A velocity command: ``geometry_msgs/Twist`` linear.x (m/s) and angular.z (rad/s)."""

    linear_x: float = 0.0
    angular_z: float = 0.0

    @property
    def is_stop(self) -> bool:
        return self.linear_x == 0.0 and self.angular_z == 0.0


STOP = Twist()


@dataclass(frozen=True)
class NavigatorConfig:
    """Attributes:
    max_age_s: inputs older than this stop the robot (seconds).
    goal_bearing_deg: bearing to drive on when no goal point is set.
    goal_point: (x, y) goal in the positioning system's frame; needs positions.
    goal_tolerance_m: the robot stops within this distance of the goal point.
    robot: motion primitives (their velocities become the Twist).
    lidar: the beam model scans are resampled onto.
    """

    max_age_s: float = 0.5
    goal_bearing_deg: float = 0.0
    goal_point: tuple[float, float] | None = None
    goal_tolerance_m: float = 0.5
    robot: RobotConfig = field(default_factory=RobotConfig)
    lidar: LidarConfig = field(default_factory=LidarConfig)

    def __post_init__(self) -> None:
        if not self.max_age_s > 0:
            raise ValueError(f"max_age_s must be > 0, got {self.max_age_s}")
        if not self.goal_tolerance_m > 0:
            raise ValueError(f"goal_tolerance_m must be > 0, got {self.goal_tolerance_m}")


class Navigator:
    """Feeds a controller from ROS-style messages and answers each tick with a Twist.

    Args:
        controller: anything with ``decide(ranges, bearing_deg, goal_bearing_deg)``.
        config: timing, goal and robot settings.
        log: called with a line of text for every refusal and state change.
    """

    def __init__(
        self,
        controller: Controller,
        config: NavigatorConfig | None = None,
        log: Callable[[str], object] | None = None,
    ) -> None:
        self.controller = controller
        self.config = config or NavigatorConfig()
        self.log = log or (lambda line: None)
        self.state = "waiting"
        self.last_decision: Decision | None = None
        self._ranges: NDArray[np.float64] | None = None
        self._scan_stamp = -math.inf
        self._bearing: float | None = None
        self._heading_stamp = -math.inf
        self._position: tuple[float, float] | None = None
        self._position_stamp = -math.inf
        self._motion_end = -math.inf
        self._command = STOP
        self._reason = ""
        self._refusals: dict[str, str] = {}
        #: Decisions taken so far.
        self.decisions = 0

    # -- inputs ----------------------------------------------------------------
    def _refuse(self, what: str, problem: str) -> bool:
        """Drop an input; log why once per new problem (a sensor may repeat one at 10 Hz)."""
        if self._refusals.get(what) != problem:
            self.log(f"refused {what}: {problem}; stopping")
        self._refusals[what] = problem
        return False

    def _accept(self, what: str) -> None:
        if self._refusals.pop(what, None) is not None:
            self.log(f"{what} usable again")

    def on_scan(self, msg: Any, stamp_s: float) -> bool:
        """Take a LaserScan stamped ``stamp_s``; a bad one is refused, logged, and stops us."""
        try:
            ranges = laserscan_to_ranges(msg, self.config.lidar)
        except ScanError as exc:
            self._ranges = None
            return self._refuse("scan", str(exc))
        self._ranges, self._scan_stamp = ranges, stamp_s
        self._accept("scan")
        return True

    def on_imu(self, msg: Any, stamp_s: float) -> bool:
        """Take a heading from a ``sensor_msgs/Imu`` orientation; a bad one stops us."""
        try:
            bearing = imu_bearing_deg(msg)
        except ValueError as exc:
            self._bearing = None
            return self._refuse("heading", str(exc))
        return self.on_bearing(bearing, stamp_s)

    def on_bearing(self, bearing_deg: float, stamp_s: float) -> bool:
        """Take a compass bearing, degrees clockwise from north."""
        if not math.isfinite(bearing_deg):
            self._bearing = None
            return self._refuse("heading", f"bearing {bearing_deg} is not finite")
        self._bearing, self._heading_stamp = bearing_deg % 360.0, stamp_s
        self._accept("heading")
        return True

    def on_position(self, x: float, y: float, stamp_s: float) -> None:
        """Take the robot's position (beacons, GPS) in the goal point's frame."""
        self._position, self._position_stamp = (float(x), float(y)), stamp_s

    # -- output ----------------------------------------------------------------
    def _halt(self, state: str, reason: str, now_s: float) -> Twist:
        if (self.state, self._reason) != (state, reason):
            self.log(f"{reason}; stopping")
        self._reason = reason
        if self.state == "driving":  # cut short: the next decision needs a scan from now on
            self._motion_end = now_s
        self.state, self._command = state, STOP
        return STOP

    def goal_bearing_deg(self) -> float:
        """The bearing to steer for: to the goal point when there is one."""
        goal = self.config.goal_point
        if goal is None or self._position is None:
            return self.config.goal_bearing_deg
        return bearing_to_point_deg(*self._position, *goal)

    def tick(self, now_s: float) -> Twist:
        """The command to publish at time ``now_s``."""
        cfg = self.config
        if cfg.goal_point is not None:
            if self._position is None or now_s - self._position_stamp > cfg.max_age_s:
                return self._halt("stale", "no fresh position", now_s)
            if math.dist(self._position, cfg.goal_point) <= cfg.goal_tolerance_m:
                return self._halt("arrived", "goal point reached", now_s)
        if self._ranges is None:
            return self._halt("stale", "no usable scan", now_s)
        if now_s - self._scan_stamp > cfg.max_age_s:
            return self._halt("stale", f"scan older than {cfg.max_age_s} s", now_s)
        if self._bearing is None:
            return self._halt("stale", "no usable heading", now_s)
        if now_s - self._heading_stamp > cfg.max_age_s:
            return self._halt("stale", f"no heading newer than {cfg.max_age_s} s", now_s)
        if self.state == "driving":
            if now_s < self._motion_end - 1e-9:  # a clock in whole nanoseconds ends on time
                return self._command
            self.state, self._command = "waiting", STOP
            return STOP
        if self._scan_stamp < self._motion_end:  # scan taken while moving: wait for one
            return STOP
        decision = self.controller.decide(self._ranges, self._bearing, self.goal_bearing_deg())
        self.last_decision = Decision.parse(decision)
        self.decisions += 1
        linear, angular = cfg.robot.velocity(self.last_decision)
        self._command = Twist(linear, angular)
        self._motion_end = now_s + cfg.robot.decision_period_s
        self.state = "driving"
        return self._command
