"""Shortest paths for SPL: exact on open floor, detours round walls, unreachable is inf."""

from __future__ import annotations

import math

import pytest

from selfnav import Box
from selfnav.sim.shortest import ShortestPaths


def test_open_floor_is_the_straight_distance_to_the_goal_line(make_world):
    world = make_world(width=10.0, length=30.0)
    paths = ShortestPaths(world)  # goal end: y >= 29
    assert paths.length(5.0, 2.0) == pytest.approx(27.0, abs=1e-6)
    # Off-axis points still go straight north: 16-connected steps cover it exactly.
    assert paths.length(2.37, 10.41) == pytest.approx(29.0 - 10.41, abs=0.11)
    assert paths.length(5.0, 29.5) == pytest.approx(0.0, abs=0.06)


def test_a_wall_forces_a_detour_within_a_few_per_cent_of_the_true_one(make_world):
    # A 9 m wall across the arena from x = 0 leaves a gap at its east end.
    world = make_world([Box(4.5, 15.0, 9.0, 0.2)], width=10.0, length=30.0)
    paths = ShortestPaths(world)
    # True shortest for a point robot in the world inflated by 0.3 m: round the corner
    # at (9.3, 14.6) -> (9.3, 15.4), then north.
    corner = (9.0 + 0.3, 15.0 - 0.1 - 0.3)
    true = math.hypot(corner[0] - 2.0, corner[1] - 5.0) + 0.8 + (29.0 - 15.4)
    got = paths.length(2.0, 5.0)
    assert true - 0.15 <= got <= true * 1.03 + 0.15


def test_an_enclosed_pocket_has_no_path(make_world):
    world = make_world([Box(5.0, 15.0, 10.0, 0.4)], width=10.0, length=30.0)
    assert ShortestPaths(world).length(5.0, 5.0) == math.inf
    with pytest.raises(ValueError, match="cell_m"):
        ShortestPaths(world, cell_m=0.0)


def test_direction_bound_is_one_on_open_floor_and_lower_behind_a_wall(make_world):
    import numpy as np

    from selfnav.evaluation.metrics import direction_bound
    from selfnav.sim.kinematics import RobotConfig
    from selfnav.sim.shapes import StartZone

    zone = [StartZone(2.0, 5.0, 0.5)]
    open_floor = make_world(width=10.0, length=30.0, zones=zone)
    paths = ShortestPaths(open_floor)
    assert paths.to_go(5.0, 2.0) == pytest.approx(27.0)
    assert direction_bound(paths, open_floor, RobotConfig()) == pytest.approx(1.0, abs=1e-3)
    walled = make_world([Box(4.5, 15.0, 9.0, 0.2)], width=10.0, length=30.0, zones=zone)
    paths = ShortestPaths(walled)
    # The initial pose's bound: its gain to the goal line over the detour round the wall.
    x, y = 2.0, 5.0
    expected = (29.0 - y) / paths.length(x, y)
    assert direction_bound(paths, walled, RobotConfig(), "initial") == pytest.approx(expected)
    assert 0.85 < expected < 0.95
    # A point sealed off from the goal counts for nothing; none reachable gives None.
    assert paths.direction_bound([np.array([[2.0, 5.0], [5.0, 15.0]])]) == pytest.approx(expected)
    sealed = ShortestPaths(make_world([Box(5.0, 15.0, 10.0, 0.4)], width=10.0, length=30.0))
    assert sealed.direction_bound([np.array([[5.0, 5.0]])]) is None
