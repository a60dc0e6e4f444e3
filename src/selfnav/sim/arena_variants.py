"""Worlds turned so that the goal lies along another bearing: the same courses, for judging
whether a controller takes the goal bearing as a parameter. (The world kinds themselves,
the paper's arena's variants among them, are :mod:`selfnav.sim.layouts`.)
"""

from __future__ import annotations

import math

from selfnav.sim import layouts
from selfnav.sim.shapes import Box, StartZone
from selfnav.sim.world import World

#: The world kinds' old names, kept for callers: the one registry is
#: :data:`selfnav.sim.layouts.KINDS` (box fields and built layouts).
LAYOUTS = layouts.KINDS
#: :func:`selfnav.sim.layouts.generate` under its old name.
generate_layout = layouts.generate


def turn_to_goal(world: World, goal_bearing_deg: float) -> World:
    """``world`` turned clockwise so that its north (the paper's goal) lies along the bearing.

    Only quarter turns (0, 90, 180, 270 degrees) keep the walls on the axes. The
    turned world is the same obstacle course relative to the goal: a controller that
    takes the goal bearing as a parameter should score the same on it.
    """
    quarter = round(float(goal_bearing_deg) / 90.0)
    if not math.isclose(goal_bearing_deg, 90.0 * quarter, abs_tol=1e-9):
        raise ValueError(f"a world turns by quarter turns only, got {goal_bearing_deg!r} degrees")
    for _ in range(quarter % 4):
        # Clockwise by 90 degrees: (x, y) -> (y, W - x); the box's own x axis turns too.
        width = world.width
        boxes = tuple(
            Box(b.y, round(width - b.x, 9), b.h, b.w, b.yaw)
            if b.yaw == 0.0
            else Box(b.y, round(width - b.x, 9), b.w, b.h, b.yaw - math.pi / 2)
            for b in world.boxes
        )
        zones = tuple(StartZone(z.y, round(width - z.x, 9), z.r) for z in world.start_zones)
        world = World(world.length, width, boxes, zones)
    return world
