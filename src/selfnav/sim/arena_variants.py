"""The paper's arena with other box sizes, rotations, density and long walls, and
worlds turned so that the goal lies along another bearing: courses a controller never
trained on, for judging how it generalises.
"""

from __future__ import annotations

import math

from selfnav.sim.shapes import Box, StartZone
from selfnav.sim.world import World

#: World kinds beyond the paper's arena, for evaluation on worlds a controller never saw:
#: ``ArenaConfig`` options by name (``arena`` is the paper's).
LAYOUTS: dict[str, dict] = {
    "arena": {},
    "rotated": {"rotated": True},
    "small-boxes": {"min_side_m": 0.2, "max_side_m": 0.6, "n_boxes": 200},
    "large-boxes": {"min_side_m": 1.0, "max_side_m": 2.5, "n_boxes": 100},
    "dense": {"n_boxes": 210},
    "walls": {"n_walls": 14, "n_boxes": 110},
}


def generate_layout(kind: str, seed: int = 0) -> World:
    """A world of one of the :data:`LAYOUTS` kinds, seeded."""
    if kind not in LAYOUTS:
        raise ValueError(f"unknown layout {kind!r}: expected one of {', '.join(LAYOUTS)}")
    return World.generate(seed, **LAYOUTS[kind])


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
