"""Vector Field Histogram (Borenstein & Koren 1991), fitted to the robot's three moves.

The scan becomes a polar histogram of obstacle density in angular sectors
(each return weighs ``(1 - d / window)^2`` and is widened by the robot's radius
plus a margin, as VFH+ does); sectors under a threshold are free. The steering
direction is the free direction nearest the goal, as in VFH's valley
selection. Only three moves exist, so the chosen direction is then matched to
the move whose heading points nearest it among the moves whose own direction is
free; with none free, the robot turns towards the emptier side.

The defaults (2.2 m window, 0.08 m margin) were picked from a small grid on the
default arena (seeds 0 and 1, 2,000 decisions): the best collision avoidance
that kept direction above 0.9.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from selfnav.decision import Decision
from selfnav.frames import heading_offset_deg
from selfnav.readings import read_scan
from selfnav.sim.kinematics import RobotConfig
from selfnav.sim.lidar import LidarConfig


class VFHController:
    """VFH steering reduced to STRAIGHT / LEFT / RIGHT.

    Args:
        sector_deg: angular resolution of the histogram (VFH's alpha).
        window_m: obstacles farther than this do not count (the active window).
        robot_radius_m: bumper radius used to widen each obstacle.
        safety_m: extra clearance added to the radius.
        threshold: density above which a sector is blocked.
        lidar: geometry of the scans.
        robot: whose moves the steering direction is matched to (the paper's).
    """

    def __init__(
        self,
        sector_deg: float = 5.0,
        window_m: float = 2.2,
        robot_radius_m: float = 0.30,
        safety_m: float = 0.08,
        threshold: float = 0.05,
        lidar: LidarConfig | None = None,
        robot: RobotConfig | None = None,
    ) -> None:
        self.lidar = lidar or LidarConfig()
        self._turn_deg = (robot or RobotConfig()).turns_deg()
        self.window_m = window_m
        self.enlarge_m = robot_radius_m + safety_m
        self.threshold = threshold
        half = self.lidar.fov_deg / 2
        self.centres_deg = np.arange(-half + sector_deg / 2, half, sector_deg)
        self._beam_deg = np.degrees(self.lidar.angles())

    def histogram(self, ranges: NDArray[np.float64]) -> NDArray[np.float64]:
        """Obstacle density per sector (``centres_deg``), from checked ranges."""
        near = ranges < self.window_m
        d = np.maximum(ranges[near], 1e-3)
        weight = (1.0 - d / self.window_m) ** 2
        widen = np.degrees(np.arcsin(np.minimum(1.0, self.enlarge_m / d)))
        gap = np.abs(self.centres_deg[:, None] - self._beam_deg[near][None, :])
        covered = gap <= widen[None, :]
        return np.where(covered, weight[None, :], 0.0).max(axis=1, initial=0.0)

    def decide(
        self, ranges: NDArray[np.float64], bearing_deg: float, goal_bearing_deg: float = 0.0
    ) -> Decision:
        r = read_scan(ranges, self.lidar.beams, bearing_deg, goal_bearing_deg)
        h = self.histogram(r)
        free = h <= self.threshold
        # The goal seen from the robot, CCW from forward: a positive offset means it is left.
        goal_deg = float(heading_offset_deg(bearing_deg, goal_bearing_deg))
        moves_free = {d: bool(free[self._sector(t)]) for d, t in self._turn_deg.items()}
        if not free.any() or not any(moves_free.values()):
            left, right = h[self.centres_deg > 0].sum(), h[self.centres_deg < 0].sum()
            return Decision.LEFT if left <= right else Decision.RIGHT
        half = self.lidar.fov_deg / 2
        target = max(-half, min(half, goal_deg))
        candidates = self.centres_deg[free]
        steer = float(candidates[np.argmin(np.abs(candidates - target))])
        options = [d for d, ok in moves_free.items() if ok]
        return min(options, key=lambda d: abs(self._turn_deg[d] - steer))

    def _sector(self, angle_deg: float) -> int:
        return int(np.argmin(np.abs(self.centres_deg - angle_deg)))
