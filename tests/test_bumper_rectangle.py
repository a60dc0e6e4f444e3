"""The optional rectangular bumper: conservative swept contact, never a missed one."""

import math

import numpy as np
import pytest

import selfnav
from selfnav import Box, Decision, Move, Pose, RobotConfig, Simulator, StartZone, World
from selfnav.sim.collision import RECT_STEP_M


def _world(*boxes: Box) -> World:
    return World(10.0, 10.0, boxes, (StartZone(1.5, 1.5, 0.5),))


def _sim(world: World, **moves: Move) -> Simulator:
    table = dict(RobotConfig().moves)
    table.update({Decision[k]: m for k, m in moves.items()})
    robot = RobotConfig(moves=table, bumper="rectangle", bumper_length_m=0.6, bumper_width_m=0.4)
    return Simulator(world, seed=0, robot=robot)


def test_front_face_stops_at_the_box_within_the_step():
    # Robot faces east; its front edge is 0.3 m ahead; the box face is 0.6 m ahead.
    sim = _sim(_world(Box(2.9, 5.0, 0.6, 2.0)))
    sim.reset(Pose(2.0, 5.0, 0.0))
    r = sim.step(Decision.STRAIGHT)
    assert r.collided
    assert 0.3 - 1.5 * RECT_STEP_M <= r.path_length_m <= 0.3


def test_corner_sweep_while_turning_on_the_spot_is_caught():
    # Turning in place sweeps the corners (0.36 m out) though the sides stay 0.2 m away.
    box = Box(5.0, 5.0 + 0.2 + 0.1 + 0.02, 0.2, 0.2)  # beside the robot's left side
    sim = _sim(_world(box), LEFT=Move(0.0, math.radians(40)))
    sim.reset(Pose(5.0 - 0.2, 5.0, 0.0))
    assert sim.step(Decision.LEFT).collided


def test_a_circle_of_the_same_width_would_pass_where_the_rectangle_hits():
    box = Box(5.0, 5.0 + 0.2 + 0.1 + 0.02, 0.2, 0.2)
    world = _world(box)
    spin = Move(0.0, math.radians(40))
    circle = Simulator(
        world,
        robot=RobotConfig(bumper_radius_m=0.2, moves={**RobotConfig().moves, Decision.LEFT: spin}),
    )
    circle.reset(Pose(4.8, 5.0, 0.0))
    assert not circle.step(Decision.LEFT).collided


def test_rectangle_never_misses_what_the_inscribed_circle_hits():
    world = World.generate(seed=3)
    rect = _sim(world)
    circle = Simulator(world, robot=RobotConfig(bumper_radius_m=0.2))
    rng = np.random.default_rng(0)
    poses = []
    while len(poses) < 400:
        p = Pose(rng.uniform(1, 19), rng.uniform(1, 99), rng.uniform(-math.pi, math.pi))
        if rect.fits(p):
            poses.append(p.as_array())
    decisions = rng.integers(1, 4, len(poses))
    _, hit_rect, _ = rect.step_many(np.array(poses), decisions)
    _, hit_circle, _ = circle.step_many(np.array(poses), decisions)
    assert hit_circle.any()
    assert not (hit_circle & ~hit_rect).any()


def test_reset_inside_a_box_is_refused_for_the_rectangle_too():
    sim = _sim(_world(Box(5.0, 5.0, 1.0, 1.0)))
    with pytest.raises(ValueError, match="not free"):
        sim.reset(Pose(5.0, 5.7, 0.0))  # rectangle's side overlaps the box
    assert selfnav.RobotConfig(bumper="rectangle").bumper_extent_m == pytest.approx(
        math.hypot(0.6, 0.6) / 2
    )


def test_rectangle_kernels_accept_read_only_obstacle_arrays():
    # Arrays from Ray's object store are read-only; the kernels must still type-check.
    from selfnav.sim.collision import rectangle_clearance

    o = World.generate(seed=0).obstacles
    frozen = [a.copy() for a in (o.polygons, o.centres, o.radii)]
    for a in frozen:
        a.setflags(write=False)
    args = (10.0, 2.0, 1.0, 0.3, 0.2)
    assert rectangle_clearance(*args, *frozen) == rectangle_clearance(
        *args, o.polygons, o.centres, o.radii
    )
