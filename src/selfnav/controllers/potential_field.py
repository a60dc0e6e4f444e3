"""Artificial potential field (Khatib 1985), fitted to the robot's three moves.

The goal pulls with a constant unit force along the goal bearing; every lidar
return closer than the influence distance ``d0`` pushes with Khatib's
``eta * (1/d - 1/d0) / d^2`` away from itself (summed over beams, so it is
scaled by the beam spacing to stay independent of the beam count). The
resultant force's direction, seen from the robot, picks the move: within half
a turn of straight ahead, STRAIGHT; otherwise the turn towards it. A robot
that only moves forwards cannot follow a force behind it, so it turns that way.

The defaults (``d0`` = 2 m, ``eta`` = 1) were picked from a small grid on the
default arena (seeds 0 and 1, 2,000 decisions); stronger repulsion trades
direction for fewer collisions, as potential fields do.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from selfnav.decision import Decision
from selfnav.frames import heading_offset_deg
from selfnav.readings import read_scan
from selfnav.sim.lidar import LidarConfig


class PotentialFieldController:
    """Attractive goal force plus repulsive obstacle forces, reduced to three moves.

    Args:
        influence_m: Khatib's ``d0``: returns farther than this exert no force.
        repulsion: Khatib's ``eta``, relative to the unit goal force.
        robot_radius_m: bumper radius, subtracted from ranges (surface distance).
        straight_cone_deg: resultant within this of forward -> STRAIGHT (half a turn).
        lidar: geometry of the scans.
    """

    def __init__(
        self,
        influence_m: float = 2.0,
        repulsion: float = 1.0,
        robot_radius_m: float = 0.30,
        straight_cone_deg: float = 10.2,
        lidar: LidarConfig | None = None,
    ) -> None:
        if not (influence_m > 0 and repulsion >= 0):
            raise ValueError("influence_m must be > 0 and repulsion >= 0")
        self.lidar = lidar or LidarConfig()
        self.influence_m = influence_m
        self.repulsion = repulsion
        self.robot_radius_m = robot_radius_m
        self.straight_cone_deg = straight_cone_deg
        angles = self.lidar.angles()
        self._cos, self._sin = np.cos(angles), np.sin(angles)
        self._spacing = self.lidar.angle_increment

    def force(self, ranges: NDArray[np.float64], goal_deg: float) -> tuple[float, float]:
        """Resultant force (forward, left) in the robot frame from checked ranges."""
        fx, fy = math.cos(math.radians(goal_deg)), math.sin(math.radians(goal_deg))
        d = np.maximum(ranges - self.robot_radius_m, 0.02)
        near = d < self.influence_m
        if near.any():
            dn = d[near]
            push = self.repulsion * (1.0 / dn - 1.0 / self.influence_m) / dn**2 * self._spacing
            fx -= float((push * self._cos[near]).sum())
            fy -= float((push * self._sin[near]).sum())
        return fx, fy

    def decide(
        self, ranges: NDArray[np.float64], bearing_deg: float, goal_bearing_deg: float = 0.0
    ) -> Decision:
        r = read_scan(ranges, self.lidar.beams, bearing_deg, goal_bearing_deg)
        goal_deg = float(heading_offset_deg(bearing_deg, goal_bearing_deg))
        fx, fy = self.force(r, goal_deg)
        angle = math.degrees(math.atan2(fy, fx))
        if abs(angle) <= self.straight_cone_deg:
            return Decision.STRAIGHT
        return Decision.LEFT if angle > 0 else Decision.RIGHT
