"""How a commanded move really drives: wheel slip and actuation latency, compiled.

A real base applies a new command ``latency`` late: for that first fraction ``f``
of the move the previous command drives on, then the new one for the rest
(``1 - f``), so a move is two arcs back to back, each swept for contact exactly
as an ideal move is. A robot that was stopped (after a reset or a bump) stays
still for the first piece. Slip scales the new command's arc length and shifts
its heading change, drawn from a generator of its own, so the collectors' own
random walk is not disturbed.

The first piece is short (the latency's share of the previous move), so for the
circular bumper it is usually proven clear without sweeping it: clearance is
1-Lipschitz, and no point of an arc lies farther from its start than the arc's
length, so a start clearance beyond the bumper radius plus that length plus
``CLEAR_MARGIN_M`` means no contact on the way and a clear start for the second
piece, whose start clearance is then not computed again. Both tests give what
sweeping would give (the margin is far above the contact tests' tolerances), so
the moves, and the records, are those of sweeping both pieces.
"""

from __future__ import annotations

import math

from numba import njit

from selfnav.sim.collision import (
    CIRCLE,
    clearance,
    first_contact,
    first_contact_rectangle,
    path_contact,
)
from selfnav.sim.kinematics import advance_xyyaw

#: Clearance beyond the bumper and the first piece's length that proves it untouched, m.
CLEAR_MARGIN_M = 1e-3


@njit(cache=True)
def move_arc(x, y, yaw, linear, angular, bumper, polygons, centres, radii):  # pragma: no cover
    """Drive one arc as ``sweep_many`` does: ``(collided, x, y, yaw, travelled)`` after it."""
    return _arc(x, y, yaw, linear, angular, bumper, polygons, centres, radii, False)


@njit(cache=True)
def _arc(x, y, yaw, linear, angular, bumper, polygons, centres, radii, clear):  # pragma: no cover
    """:func:`move_arc`; ``clear``: the circular bumper is known to start clear."""
    if bumper[0] == CIRCLE:
        if clear:
            contact = path_contact(x, y, yaw, linear, angular, bumper[1], polygons, centres, radii)
        else:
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
    clear = False  # the first piece is proven untouched (circular bumper)
    if f > 0.0 and (previous[0] > 0.0 or previous[1] != 0.0):
        first, turn = previous[0] * f, previous[1] * f
        if bumper[0] == CIRCLE:
            room = clearance(x, y, polygons, centres, radii) - abs(first)
            clear = room > bumper[1] + CLEAR_MARGIN_M
        if clear:
            x, y, yaw = advance_xyyaw(x, y, yaw, first, turn, 1.0)
        else:
            hit, x, y, yaw, _ = move_arc(x, y, yaw, first, turn, bumper, polygons, centres, radii)
            if hit:
                return True, x, y, yaw, previous[0], previous[1]
    hit, x, y, yaw, _ = _arc(
        x, y, yaw, linear * (1.0 - f), angular * (1.0 - f), bumper, polygons, centres, radii, clear
    )
    return hit, x, y, yaw, linear, angular
