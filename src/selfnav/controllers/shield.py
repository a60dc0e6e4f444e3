"""A safety shield at run time: veto any move whose swept bumper would touch the current scan.

The shield sees only what the robot sees: the points of the current scan (no
map, no memory). For each of the three moves it sweeps the bumper (a circle of
the bumper's radius plus ``margin_m``) along the move's exact arc and vetoes the
move when any scan point falls inside. The wrapped controller then picks the best
remaining move (its :meth:`choose` with the vetoed moves ruled out, when it has
one; otherwise its own pick if allowed, else the first allowed move). When every
move is vetoed the robot turns instead of driving straight: the wrapped
controller's preferred turn.

It catches the one-move mistakes a network makes (driving into a box it can see);
it cannot see behind the lidar's field of view nor plan ahead. Evaluations report
controllers with and without it; a network must meet its targets on its own.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from selfnav.controllers.base import Controller
from selfnav.decision import Decision
from selfnav.readings import read_scan
from selfnav.sim.kinematics import RobotConfig
from selfnav.sim.lidar import LidarConfig


def _arc_distances(
    px: NDArray[np.float64], py: NDArray[np.float64], linear: float, angular: float
) -> NDArray[np.float64]:
    """Distance from points (robot frame, x forward) to the path of the robot's centre."""
    if abs(angular) < 1e-12:
        t = np.clip(px, 0.0, linear)
        return np.hypot(px - t, py)
    rho = linear / abs(angular)
    sign = 1.0 if angular > 0 else -1.0
    # The centre of the turn is at (0, sign * rho); the path starts at angle -pi/2 around it
    # (for a left turn) and sweeps |angular| counter-clockwise (clockwise for a right turn).
    dx, dy = px, py - sign * rho
    phi = np.arctan2(dy, dx)
    start = -sign * math.pi / 2
    swept = np.mod(sign * (phi - start), 2 * math.pi)
    on_arc = swept <= abs(angular)
    radial = np.abs(np.hypot(dx, dy) - rho)
    ex = rho * math.sin(abs(angular))
    ey = sign * rho * (1 - math.cos(abs(angular)))
    ends = np.minimum(np.hypot(px, py), np.hypot(px - ex, py - ey))
    return np.where(on_arc, radial, ends)


class ShieldedController:
    """``controller`` behind the scan-based veto.

    Args:
        controller: the controller to protect.
        margin_m: extra clearance beyond the bumper radius.
        robot: the robot's moves and bumper (a rectangle is covered by its circumscribed
            circle).
        lidar: scan geometry.
    """

    def __init__(
        self,
        controller: Controller,
        margin_m: float = 0.02,
        robot: RobotConfig | None = None,
        lidar: LidarConfig | None = None,
    ) -> None:
        if not (math.isfinite(margin_m) and margin_m >= 0):
            raise ValueError(f"margin_m must be finite and >= 0, got {margin_m!r}")
        self.controller = controller
        self.robot = robot or RobotConfig()
        self.lidar = lidar or LidarConfig()
        self.radius_m = self.robot.bumper_extent_m + margin_m
        self._cos, self._sin = np.cos(self.lidar.angles()), np.sin(self.lidar.angles())
        self._moves = self.robot.move_table()
        self.vetoes = 0
        self.decisions = 0

    def allowed(self, ranges: NDArray[np.float64]) -> NDArray[np.bool_]:
        """(3,) whether STRAIGHT, LEFT, RIGHT keep the swept bumper clear of the scan."""
        r = read_scan(ranges, self.lidar.beams, 0.0, 0.0)
        # Returns closer than the minimum range (-inf, now 0) sit at the minimum range.
        r = np.maximum(r, self.lidar.min_range_m)
        seen = np.isfinite(r)
        px, py = r[seen] * self._cos[seen], r[seen] * self._sin[seen]
        out = np.ones(3, dtype=bool)
        for d in (1, 2, 3):
            linear, angular = self._moves[d]
            if len(px):
                out[d - 1] = bool(_arc_distances(px, py, linear, angular).min() > self.radius_m)
        return out

    def decide(
        self, ranges: NDArray[np.float64], bearing_deg: float, goal_bearing_deg: float = 0.0
    ) -> Decision:
        self.decisions += 1
        allowed = self.allowed(ranges)
        choose = getattr(self.controller, "choose", None)
        first = (
            choose(ranges, bearing_deg, goal_bearing_deg)
            if choose
            else self.controller.decide(ranges, bearing_deg, goal_bearing_deg)
        )
        if allowed[int(first) - 1]:
            return first
        self.vetoes += 1
        if not allowed.any():
            # Nothing is clear: turn rather than drive on (the preferred turn).
            if first != Decision.STRAIGHT:
                return first
            allowed = np.array([False, True, True])
        if choose:
            return choose(ranges, bearing_deg, goal_bearing_deg, allowed=allowed)
        return Decision(int(np.flatnonzero(allowed)[0]) + 1)
