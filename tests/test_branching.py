"""Branching labels: exact (brute force agrees), replayable, and right on worlds worked by hand."""

from __future__ import annotations

import numpy as np
import pytest

from selfnav import Box, Simulator, World
from selfnav.collection.branching import BranchingLabeller, reference_labels
from selfnav.frames import Pose
from selfnav.sim.compiled import Arena


def _free_poses(world: World, n: int, seed: int, y_range=None) -> np.ndarray:
    rng = np.random.default_rng(seed)
    lo, hi = y_range or (0.0, world.length)
    poses = []
    while len(poses) < n:
        x, y = rng.uniform(0, world.width), rng.uniform(lo, hi)
        if world.is_free((x, y)):
            poses.append((x, y, rng.uniform(-np.pi, np.pi)))
    return np.array(poses)


@pytest.fixture(scope="module")
def arena_world() -> World:
    return World.generate(seed=0)


@pytest.mark.parametrize(("horizon", "n"), [(0, 40), (2, 60), (3, 60), (5, 25)])
def test_compiled_labels_agree_with_the_brute_force_reference(arena_world, horizon, n):
    # Random states all over, and some by the goal end, where sequences finish early.
    poses = np.vstack(
        [_free_poses(arena_world, n, horizon), _free_poses(arena_world, 10, 7, (96.5, 99.2))]
    )
    compiled = BranchingLabeller(Arena.build(arena_world), horizon).label(poses)
    reference = reference_labels(Simulator(arena_world, seed=0), poses, horizon)
    np.testing.assert_array_equal(compiled.safe, reference.safe)
    np.testing.assert_allclose(compiled.progress_m, reference.progress_m, rtol=0, atol=1e-9)
    assert 0 < compiled.safe.mean() < 1  # the test set holds both kinds


def test_labels_agree_for_another_goal_bearing(arena_world):
    poses = _free_poses(arena_world, 30, 3)
    compiled = BranchingLabeller(Arena.build(arena_world, goal_bearing_deg=90.0), 3).label(poses)
    sim = Simulator(arena_world, seed=0, goal_bearing_deg=90.0)
    reference = reference_labels(sim, poses, 3)
    np.testing.assert_array_equal(compiled.safe, reference.safe)
    np.testing.assert_allclose(compiled.progress_m, reference.progress_m, rtol=0, atol=1e-9)


def test_a_safe_move_replays_without_collision_and_reaches_its_progress(arena_world):
    poses = _free_poses(arena_world, 80, 11)
    labels = BranchingLabeller(Arena.build(arena_world), 5).label(poses)
    sim = Simulator(arena_world, seed=0)
    checked = 0
    for pose, safe, progress, paths in zip(
        poses, labels.safe, labels.progress_m, labels.paths, strict=True
    ):
        for m in range(3):
            if not safe[m]:
                assert np.isnan(progress[m]) and not paths[m].any()
                continue
            sim.reset(Pose(*pose))
            assert paths[m][0] == m + 1
            for d in paths[m]:
                result = sim.step(int(d))
                assert not result.collided
                if result.reached_goal:
                    break
            else:
                gained = (sim.pose.y - pose[1]) * 1.0 + (sim.pose.x - pose[0]) * 0.0
                assert gained == pytest.approx(progress[m], abs=1e-9)
            checked += 1
    assert checked > 100


def test_open_floor_facing_the_goal_goes_straight(make_world):
    world = make_world(width=20.0, length=40.0)
    labels = BranchingLabeller(Arena.build(world), 5).label(np.array([[10.0, 10.0, np.pi / 2]]))
    assert labels.safe.all()
    # Six straight moves of 0.45 m; a first turn can never catch up.
    assert labels.progress_m[0, 0] == pytest.approx(6 * 0.45)
    assert labels.progress_m[0, 1] < labels.progress_m[0, 0]
    assert labels.paths[0, 0].tolist() == [1] * 6


def test_a_wall_ahead_makes_straight_unsafe(make_world):
    # A box across the robot's path 0.5 m ahead of its bumper.
    world = make_world([Box(10.0, 11.2, 6.0, 0.4)], width=20.0, length=40.0)
    labels = BranchingLabeller(Arena.build(world), 2).label(np.array([[10.0, 10.0, np.pi / 2]]))
    assert not labels.safe[0, 0]
    assert np.isnan(labels.progress_m[0, 0])


def test_bad_horizon_is_refused(arena_world):
    with pytest.raises(ValueError, match="horizon"):
        BranchingLabeller(Arena.build(arena_world), -1)
    with pytest.raises(ValueError, match="horizon"):
        BranchingLabeller(Arena.build(arena_world), 2.5)  # type: ignore[arg-type]
