"""A greedy reactive controller: the clearest-enough move that points nearest the goal.

A simple hand-written baseline that needs no training; the default-arena demo
drives it.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from selfnav.decision import Decision
from selfnav.frames import heading_offset_deg
from selfnav.readings import read_scan
from selfnav.sim.kinematics import RobotConfig
from selfnav.sim.lidar import LidarConfig


class GreedyController:
    """Among moves whose cone of beams is clear for ``clear_m``, take the one nearest the goal.

    Args:
        clear_m: free distance wanted ahead of a move, metres.
        cone_deg: half-width of the cone of beams checked around each move's direction.
        lidar: geometry of the scans it will be given.
        robot: whose moves it chooses between (the paper's).
    """

    def __init__(
        self,
        clear_m: float = 1.2,
        cone_deg: float = 30.0,
        lidar: LidarConfig | None = None,
        robot: RobotConfig | None = None,
    ) -> None:
        self.clear_m = clear_m
        self.lidar = lidar or LidarConfig()
        self._turn_deg = (robot or RobotConfig()).turns_deg()
        angles = np.degrees(self.lidar.angles())
        self._cones = {d: np.abs(angles - turn) <= cone_deg for d, turn in self._turn_deg.items()}

    def decide(
        self, ranges: NDArray[np.float64], bearing_deg: float, goal_bearing_deg: float = 0.0
    ) -> Decision:
        r = read_scan(ranges, self.lidar.beams, bearing_deg, goal_bearing_deg)
        clearance = {d: float(r[cone].min()) for d, cone in self._cones.items()}
        safe = [d for d, c in clearance.items() if c >= self.clear_m]
        if not safe:
            return max(clearance, key=clearance.__getitem__)
        # Bearings turn clockwise, so a left turn (CCW) lowers the bearing.
        return min(
            safe,
            key=lambda d: abs(
                float(heading_offset_deg(bearing_deg - self._turn_deg[d], goal_bearing_deg))
            ),
        )
