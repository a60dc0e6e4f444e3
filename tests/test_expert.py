"""The privileged expert: look-ahead choices on hand-built worlds, and the supervised protocol."""

from __future__ import annotations

import math

import numpy as np
import pytest

from selfnav import Box, Decision, Pose, Simulator, StartZone, World
from selfnav.collection.expert_data import ExpertWalker
from selfnav.controllers.expert import Expert, ExpertConfig, ExpertController
from selfnav.evaluation.rollout import drive
from selfnav.frames import Sector, bearing_to_yaw, sector_of, yaw_to_bearing_deg


def open_field() -> World:
    return World(20.0, 20.0, (), (StartZone(1.0, 1.0, 0.5),))


def facing(bearing_deg: float, x: float = 10.0, y: float = 10.0) -> Pose:
    return Pose(x, y, bearing_to_yaw(bearing_deg))


@pytest.mark.parametrize(
    ("bearing", "goal", "expected"),
    [
        (0.0, 0.0, Decision.STRAIGHT),  # facing the goal
        (90.0, 0.0, Decision.LEFT),  # goal on the left
        (270.0, 0.0, Decision.RIGHT),  # goal on the right
        (0.0, 90.0, Decision.RIGHT),  # goal east: nothing hard-codes north
        (45.0, 90.0, Decision.RIGHT),
    ],
)
def test_in_an_open_field_the_expert_turns_towards_the_goal(bearing, goal, expected):
    expert = Expert(open_field(), goal_bearing_deg=goal)
    assert expert.choose(facing(bearing)) is expected


def test_a_wall_ahead_makes_it_turn_away_in_time():
    # A wide box 2.5 m ahead across the robot's path, while it faces the goal (north).
    world = World(20.0, 20.0, (Box(10.0, 12.7, 6.0, 0.4),), (StartZone(1.0, 1.0, 0.5),))
    sim = Simulator(world)
    sim.reset(facing(0.0))
    controller = ExpertController(sim)
    decisions = []
    for _ in range(30):
        decision = controller.decide(sim.scan(), sim.bearing_deg)
        decisions.append(decision)
        assert not sim.step(decision).collided
    assert decisions[0] is Decision.STRAIGHT
    assert {Decision.LEFT, Decision.RIGHT} & set(decisions[:6])


def test_moves_that_collide_at_once_score_worst(default_world):
    expert = Expert(default_world)
    sim = Simulator(default_world)
    rng = np.random.default_rng(0)
    checked = 0
    while checked < 40:
        pose = Pose(rng.uniform(0, 20), rng.uniform(0, 100), rng.uniform(-np.pi, np.pi))
        if not default_world.is_free(pose, 0.3):
            continue
        hits = sim.step_many(np.array([pose.as_array()] * 3), [1, 2, 3])[1]
        if hits.all() or not hits.any():
            continue
        values = expert.values(pose)
        assert values[hits].max() < values[~hits].min()
        assert not hits[int(expert.choose(pose)) - 1]
        checked += 1


def test_depth_and_weights_are_validated():
    with pytest.raises(ValueError, match="depth"):
        ExpertConfig(depth=0)
    with pytest.raises(ValueError, match="heading_weight"):
        ExpertConfig(heading_weight=-1.0)
    assert Expert(open_field(), depth=2).depth == 2


def test_controller_plans_from_the_simulators_true_pose(default_world):
    sim = Simulator(default_world, seed=0)
    controller = ExpertController(sim, depth=4)
    ignored = np.full(667, np.inf)
    assert controller.decide(ignored, 123.0) == Expert(default_world).choose(sim.pose)


def test_expert_drives_the_default_arena_north_without_collisions(default_world):
    sim = Simulator(default_world, seed=0)
    run = drive(sim, ExpertController(sim), 600)
    direction = (run.ends[:, 1] - run.starts[:, 1]).sum() / run.path_length_m.sum()
    assert not run.collided.any()
    assert direction > 0.85


@pytest.fixture(scope="module")
def protocol(default_world):
    w = ExpertWalker(default_world, np.random.default_rng(0))
    return w, w.run(1500)


def test_protocol_resets_after_five_decisions_in_sector_n(default_world, protocol):
    walker, raw = protocol
    sim = Simulator(default_world)
    sectors = [sector_of(float(yaw_to_bearing_deg(yaw))) for yaw in raw.poses[:, 2]]
    for ep in np.unique(raw.episodes)[:-1]:
        rows = np.flatnonzero(raw.episodes == ep)
        run = 0
        for r in rows:
            run = run + 1 if sectors[r] is Sector.N else 0
            assert run <= 5
        last = rows[-1]
        end = sim.step_many(raw.poses[last][None], [raw.decisions[last]])[0][0]
        # A run ends on a collision, at the goal end, or after five decisions in N.
        assert not raw.good[last] or sim.at_goal(Pose.from_array(end)) or run == 5
    assert walker.counts["north_resets"] > 50


def test_protocol_records_are_good_exactly_when_the_move_did_not_collide(default_world, protocol):
    _, raw = protocol
    sim = Simulator(default_world)
    _, hit, _ = sim.step_many(raw.poses, raw.decisions)
    np.testing.assert_array_equal(raw.good, ~hit)
    assert raw.good.sum() == 1500
    steps_restart = raw.steps[np.r_[True, raw.episodes[1:] != raw.episodes[:-1]]]
    assert (steps_restart == 0).all()


def test_protocol_covers_every_orientation(protocol):
    _, raw = protocol
    offsets = np.array([float(yaw_to_bearing_deg(yaw)) for yaw in raw.poses[:, 2]])
    sectors = {sector_of(b) for b in offsets}
    assert sectors == set(Sector)
    assert math.isclose(raw.good.mean(), 1.0, abs_tol=0.01)
