"""How a commanded move really drives: wheel slip and actuation latency, compiled.

A real base applies a new command ``latency`` late: for that first fraction ``f``
of the move the previous command drives on, then the new one for the rest
(``1 - f``), so a move is two arcs back to back, each swept for contact exactly
as an ideal move is. A robot that was stopped (after a reset or a bump) stays
still for the first piece. Slip scales the new command's arc length and shifts
its heading change, drawn from a generator of its own, so the collectors' own
random walk is not disturbed.
"""

from __future__ import annotations

import math

from numba import njit

from selfnav.sim.collision import CIRCLE, first_contact, first_contact_rectangle
from selfnav.sim.kinematics import advance_xyyaw


@njit(cache=True)
def move_arc(x, y, yaw, linear, angular, bumper, polygons, centres, radii):  # pragma: no cover
    """Drive one arc as ``sweep_many`` does: ``(collided, x, y, yaw, travelled)`` after it."""
    if bumper[0] == CIRCLE:
        contact = first_contact(x, y, yaw, linear, angular, bumper[1], polygons, centres, radii)
        hit = contact <= linear
    else:
        contact = first_contact_rectangle(
            x, y, yaw, linear, angular, bumper[2], bumper[3], polygons, centres, radii
        )
        hit = contact < math.inf
    fraction = 1.0
    if hit:
        fraction = contact / linear if linear > 0.0 else 0.0
    nx, ny, nyaw = advance_xyyaw(x, y, yaw, linear, angular, fraction)
    return hit, nx, ny, nyaw, linear * fraction


@njit(cache=True)
def actuated_move(
    x, y, yaw, previous, linear, angular, motion, rng, bumper, polygons, centres, radii
):  # pragma: no cover - compiled
    """A commanded move ``(linear, angular)`` driven with slip and latency.

    ``previous`` is the ``[linear, angular]`` command still driving (zeros: stopped),
    ``motion`` is :meth:`selfnav.sim.realism.MotionRealism.kernel_array`. Returns
    ``(collided, x, y, yaw, linear, angular)``: where it ended and the (slipped)
    command driving at the end, which the next move's latency continues.
    """
    if motion[0] > 0.0:
        linear = linear * max(0.0, 1.0 + motion[0] * rng.standard_normal())
    if motion[1] > 0.0:
        angular = angular + motion[1] * rng.standard_normal()
    f = motion[2]
    if f > 0.0 and (previous[0] > 0.0 or previous[1] != 0.0):
        hit, x, y, yaw, _ = move_arc(
            x, y, yaw, previous[0] * f, previous[1] * f, bumper, polygons, centres, radii
        )
        if hit:
            return True, x, y, yaw, previous[0], previous[1]
    hit, x, y, yaw, _ = move_arc(
        x, y, yaw, linear * (1.0 - f), angular * (1.0 - f), bumper, polygons, centres, radii
    )
    return hit, x, y, yaw, linear, angular
