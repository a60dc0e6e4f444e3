"""Goal points: a goal ``(x, y)`` and a tolerance instead of only a bearing.

The paper heads for a bearing and calls a run done at the far wall; its future work
asks the robot to "stop when the goal is reached". With a goal point the compass
row is computed from the bearing to the point (from the robot's position, which the
real robot gets from its positioning system), and a move ends where the robot
centre first comes within the tolerance of the point.

What :func:`arrival_fraction` guarantees: it checks the arc at points no more than
:data:`ARRIVAL_STEP_M` apart, so the robot stops at most that far past the edge of
the tolerance disc; an arc that dips into the disc along less than that length of
its path (a graze deeper than ``ARRIVAL_STEP_M ** 2 / (8 r)``, 0.025 mm for
``r = 0.5`` m, always has that length inside) may pass it unnoticed.
"""

from __future__ import annotations

import math

from numba import njit

from selfnav.frames import yaw_to_bearing_deg
from selfnav.sim.kinematics import advance_xyyaw

#: Largest stretch of a move's arc between two goal checks, metres.
ARRIVAL_STEP_M = 0.01


def bearing_to_point_deg(x: float, y: float, goal_x: float, goal_y: float) -> float:
    """Compass bearing from a position to a goal point, degrees CW from north."""
    return float(yaw_to_bearing_deg(math.atan2(goal_y - y, goal_x - x)))


@njit(cache=True)
def arrival_fraction(x, y, yaw, linear_m, angular_rad, upto, gx, gy, r):  # pragma: no cover
    """First fraction (0, upto] of the arc at which the centre is within ``r`` of the
    point ``(gx, gy)``; -1.0 if it never is (start excluded: a robot reset inside the
    disc arrives on its first move)."""
    steps = max(1, int(math.ceil(linear_m * upto / ARRIVAL_STEP_M)))
    for i in range(1, steps + 1):
        f = upto * i / steps
        px, py, _ = advance_xyyaw(x, y, yaw, linear_m, angular_rad, f)
        if math.hypot(px - gx, py - gy) <= r:
            return f
    return -1.0
