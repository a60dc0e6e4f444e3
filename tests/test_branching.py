"""Branching labels: exact (brute force agrees), replayable, and right on worlds worked by hand."""

from __future__ import annotations

import numpy as np
import pytest

from selfnav import Box, Simulator, World
from selfnav.frames import Pose
from selfnav.sim import layouts
from selfnav.sim.branching import (
    MAX_SAFETY_HORIZON,
    BranchingLabeller,
    _circles_clear,
    reference_labels,
)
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


@pytest.fixture(scope="module")
def office_world() -> World:
    return layouts.generate("office", 1000)


def test_a_deeper_safety_horizon_agrees_with_the_brute_force_reference(office_world):
    # Desk nooks and door jambs: traps a short horizon does not see, a deeper one does.
    poses = _free_poses(office_world, 40, 5)
    arena = Arena.build(office_world)
    deep = BranchingLabeller(arena, 1, 5).label(poses)
    reference = reference_labels(Simulator(office_world, seed=0), poses, 1, 5)
    np.testing.assert_array_equal(deep.safe, reference.safe)
    np.testing.assert_allclose(deep.progress_m, reference.progress_m, rtol=0, atol=1e-9)
    shallow = BranchingLabeller(arena, 1).label(poses)
    assert (shallow.safe & ~deep.safe).any()  # the test set holds traps only 5 moves see
    assert not (deep.safe & ~shallow.safe).any()
    # Safe moves keep their progress at H; the moves found unsafe lose it and their path.
    both = deep.safe & shallow.safe
    np.testing.assert_array_equal(deep.progress_m[both], shallow.progress_m[both])
    assert not deep.paths[~deep.safe].any()
    assert (deep.horizon, deep.safety_horizon) == (1, 5)


def test_a_clear_lap_proves_survival_and_a_blocked_one_does_not(make_world):
    # LEFT for ever runs on a circle of 0.95 m: its bumper sweeps radii 0.65 .. 1.25 m
    # about a centre 0.95 m to the robot's left (here at x = 9.05 m, y = 10 m).
    arena = Arena.build(make_world(width=20.0, length=40.0))
    left_centre_post = make_world([Box(9.05, 10.0, 0.3, 0.3)], width=20.0, length=40.0)
    post_on_the_lap = make_world([Box(9.05, 11.0, 0.3, 0.3)], width=20.0, length=40.0)
    both_laps_blocked = make_world(
        [Box(9.05, 11.0, 0.3, 0.3), Box(10.95, 11.0, 0.3, 0.3)], width=20.0, length=40.0
    )

    def clear(a: Arena) -> bool:
        return bool(_circles_clear(10.0, 10.0, np.pi / 2, a.moves, a.bumper, a.polygons,
                                   a.centres, a.radii))  # fmt: skip

    assert clear(arena)
    assert clear(Arena.build(left_centre_post))  # inside the lap's hole
    assert clear(Arena.build(post_on_the_lap))  # RIGHT's lap is still free
    assert not clear(Arena.build(both_laps_blocked))


def test_a_closed_room_with_room_to_circle_is_safe_at_any_depth(make_world):
    # A closed 3.2 m room: no 21 moves fit in it except circling, which the lap proves.
    walls = [
        Box(6.6, 4.95, 3.4, 0.1),
        Box(6.6, 8.25, 3.4, 0.1),
        Box(4.95, 6.6, 0.1, 3.4),
        Box(8.25, 6.6, 0.1, 3.4),
    ]
    room = Arena.build(make_world(walls, width=20.0, length=40.0))
    labels = BranchingLabeller(room, 2, MAX_SAFETY_HORIZON).label(
        np.array([[7.55, 6.6, np.pi / 2]])
    )
    assert labels.safe[0, 1]  # LEFT, then LEFT for ever, about the room's centre


def test_bad_safety_horizon_is_refused(arena_world):
    arena = Arena.build(arena_world)
    with pytest.raises(ValueError, match="safety_horizon must be in 5"):
        BranchingLabeller(arena, 5, 4)
    with pytest.raises(ValueError, match="safety_horizon"):
        BranchingLabeller(arena, 5, MAX_SAFETY_HORIZON + 1)
    with pytest.raises(ValueError, match="safety_horizon must be an integer"):
        BranchingLabeller(arena, 5, 7.0)  # type: ignore[arg-type]
