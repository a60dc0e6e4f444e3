"""The simulator API: start, resets, decisions, scans, goal arrival and sensor noise."""

from __future__ import annotations

import math

import numpy as np
import pytest

from selfnav import (
    CompassConfig,
    Decision,
    LidarConfig,
    Pose,
    Simulator,
    StartZone,
    StepResult,
    World,
)


def in_some_zone(world: World, pose: Pose) -> bool:
    return any(math.hypot(pose.x - z.x, pose.y - z.y) <= z.r + 1e-9 for z in world.start_zones)


def nearest_zone(world: World, pose: Pose) -> int:
    return int(np.argmin([math.hypot(pose.x - z.x, pose.y - z.y) for z in world.start_zones]))


# -- the start -------------------------------------------------------------------------


def test_robot_starts_at_the_first_zone_facing_the_goal(default_world):
    sim = Simulator(default_world, seed=0)
    zone = default_world.start_zones[0]
    assert (sim.pose.x, sim.pose.y) == (zone.x, zone.y)
    assert sim.pose.yaw == pytest.approx(math.pi / 2)  # north in REP 103
    assert sim.bearing_deg == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize(("goal", "yaw"), [(90.0, 0.0), (180.0, -math.pi / 2), (270.0, math.pi)])
def test_initial_heading_follows_the_goal_bearing(default_world, goal, yaw):
    sim = Simulator(default_world, goal_bearing_deg=goal)
    assert math.remainder(sim.pose.yaw - yaw, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)
    assert sim.bearing_deg == pytest.approx(goal, abs=1e-9)


def test_goal_bearing_must_be_finite(default_world):
    with pytest.raises(ValueError, match="goal_bearing_deg"):
        Simulator(default_world, goal_bearing_deg=math.nan)


# -- resets ----------------------------------------------------------------------------


def test_reset_puts_the_robot_in_a_start_zone_with_a_random_yaw(default_world):
    sim = Simulator(default_world, seed=1)
    poses = [sim.reset() for _ in range(200)]
    for pose in poses:
        assert in_some_zone(default_world, pose)
        assert default_world.is_free(pose)
    assert sim.pose == poses[-1]
    yaws = np.array([p.yaw for p in poses])
    assert yaws.min() < -2.5 and yaws.max() > 2.5
    assert len(np.unique(yaws)) == len(yaws)
    zones_used = {nearest_zone(default_world, p) for p in poses}
    assert zones_used == set(range(10))


def test_resets_are_deterministic_given_the_seed(default_world):
    a, b, c = (Simulator(default_world, seed=s) for s in (4, 4, 5))
    seq_a = [a.reset() for _ in range(10)]
    assert seq_a == [b.reset() for _ in range(10)]
    assert seq_a != [c.reset() for _ in range(10)]


def test_reset_to_a_given_pose(default_world):
    sim = Simulator(default_world)
    zone = default_world.start_zones[3]
    pose = Pose(zone.x, zone.y, 0.25)
    assert sim.reset(pose=pose) == pose
    assert sim.pose == pose
    assert sim.bearing_deg == pytest.approx(90 - math.degrees(0.25))


def test_reset_inside_a_box_is_refused_with_a_clear_error(default_world):
    box = default_world.boxes[0]
    sim = Simulator(default_world)
    before = sim.pose
    with pytest.raises(ValueError, match="not free"):
        sim.reset(pose=Pose(box.x, box.y, 0.0))
    assert sim.pose == before


@pytest.mark.parametrize("xy", [(-1.0, 5.0), (10.0, 0.1), (10.0, 150.0)])
def test_reset_outside_the_arena_or_into_a_wall_is_refused(default_world, xy):
    with pytest.raises(ValueError, match="not free"):
        Simulator(default_world).reset(pose=Pose(*xy, 0.0))


@pytest.mark.parametrize(
    ("args", "field"),
    [((math.nan, 1.0, 0.0), "x"), ((1.0, math.inf, 0.0), "y"), ((1.0, 1.0, math.nan), "yaw")],
)
def test_pose_rejects_non_finite_values(args, field):
    with pytest.raises(ValueError, match=rf"Pose\.{field}"):
        Pose(*args)


def test_pose_rejects_non_numbers():
    with pytest.raises(ValueError, match=r"Pose\.x"):
        Pose("1", 2.0, 0.0)  # type: ignore[arg-type]


# -- decisions -------------------------------------------------------------------------


def test_decisions_are_numbered_as_in_the_paper():
    assert (int(Decision.STRAIGHT), int(Decision.LEFT), int(Decision.RIGHT)) == (1, 2, 3)


@pytest.mark.parametrize("value", [Decision.LEFT, 2, np.int64(2), "LEFT", "left", " Left "])
def test_decisions_by_enum_number_or_name(empty_world, value):
    sim = Simulator(empty_world)
    sim.reset(pose=Pose(10, 10, 0.0))
    r = sim.step(value)
    assert r.decision is Decision.LEFT
    assert r.pose.yaw > 0


@pytest.mark.parametrize("value", [7, 0, -1, "UP", "", None, 2.0, True, [1]])
def test_unknown_decision_is_a_clear_value_error(default_world, value):
    sim = Simulator(default_world)
    before = sim.pose
    with pytest.raises(ValueError, match="unknown decision") as caught:
        sim.step(value)
    assert "STRAIGHT" in str(caught.value)
    assert sim.pose == before


@pytest.mark.parametrize("decisions", [[1, 4], [0, 1], [1], [1, 2, 3]])
def test_step_many_rejects_bad_decisions(default_world, decisions):
    poses = [[10.0, 2.0, 0.0], [10.0, 2.0, 1.0]]
    with pytest.raises(ValueError, match="decisions"):
        Simulator(default_world).step_many(poses, decisions)


def test_step_many_rejects_poses_of_the_wrong_shape(default_world):
    with pytest.raises(ValueError, match=r"\(n, 3\)"):
        Simulator(default_world).step_many([[1.0, 2.0]], [1])


def test_step_reports_what_it_did(empty_world):
    sim = Simulator(empty_world)
    start = sim.reset(pose=Pose(10.0, 10.0, math.pi / 2))
    r = sim.step(Decision.STRAIGHT)
    assert isinstance(r, StepResult)
    assert r.decision is Decision.STRAIGHT
    assert r.start == start
    assert (r.pose.x, r.pose.y) == pytest.approx((10.0, 10.45), abs=1e-12)
    assert not r.collided and not r.reached_goal
    assert r.path_length_m == pytest.approx(0.45)
    assert sim.pose == r.pose


def test_a_collision_leaves_the_robot_at_the_contact_and_does_not_reset(empty_world):
    sim = Simulator(empty_world)
    sim.reset(pose=Pose(10.0, 19.5, math.pi / 2))
    r = sim.step(Decision.STRAIGHT)
    assert r.collided
    assert sim.pose == r.pose
    assert sim.pose.y == pytest.approx(19.7, abs=1e-9)


# -- scans -----------------------------------------------------------------------------


def test_scan_returns_a_fresh_array_every_call(default_world):
    sim = Simulator(default_world)
    first = sim.scan()
    kept = first.copy()
    first[:] = -1.0
    second = sim.scan()
    assert second is not first
    np.testing.assert_array_equal(second, kept)
    many = sim.scan_many([sim.pose.as_array()])
    many[:] = 0.0
    np.testing.assert_array_equal(sim.scan_many([sim.pose.as_array()])[0], kept)


def test_scan_follows_the_robot(empty_world):
    sim = Simulator(empty_world)
    sim.reset(pose=Pose(10.0, 17.0, math.pi / 2))
    assert sim.scan()[333] == pytest.approx(3.0, abs=1e-9)
    sim.step(Decision.STRAIGHT)
    assert sim.scan()[333] == pytest.approx(2.55, abs=1e-9)


# -- the goal --------------------------------------------------------------------------


def test_at_goal_within_1_m_of_the_north_wall(default_world):
    sim = Simulator(default_world)
    assert sim.at_goal(Pose(10.0, 99.01, 0.0))
    assert sim.at_goal(Pose(3.0, 99.5, 2.0))
    assert not sim.at_goal(Pose(10.0, 98.9, 0.0))
    assert not sim.at_goal(Pose(19.5, 50.0, 0.0))  # near the east wall is not the goal


def test_reaching_the_north_end_is_reported(make_world):
    world = make_world(length=20.0)
    sim = Simulator(world)
    sim.reset(pose=Pose(10.0, 18.3, math.pi / 2))
    assert not sim.step(Decision.STRAIGHT).reached_goal  # 18.75: not yet
    r = sim.step(Decision.STRAIGHT)  # 19.2: within 1 m of the north wall, not touching it
    assert r.reached_goal and not r.collided


def test_an_east_goal_is_reached_at_the_east_wall(make_world):
    world = make_world()
    sim = Simulator(world, goal_bearing_deg=90.0)
    assert sim.at_goal(Pose(19.1, 10.0, 0.0))
    assert not sim.at_goal(Pose(10.0, 19.5, 0.0))  # the north end means nothing here
    sim.reset(pose=Pose(18.7, 10.0, 0.0))
    r = sim.step(Decision.STRAIGHT)
    assert r.reached_goal and not r.collided


def test_a_south_west_goal_is_reached_in_the_south_west_corner(make_world):
    world = make_world(zones=(StartZone(10.0, 10.0, 1.0),))
    sim = Simulator(world, goal_bearing_deg=225.0)
    # Along bearing 225 the far corner is (0, 0); the goal region is within 1 m of it
    # measured along the goal direction.
    assert sim.at_goal(Pose(0.5, 0.5, 0.0))
    assert not sim.at_goal(Pose(10.0, 10.0, 0.0))
    assert not sim.at_goal(Pose(19.5, 19.5, 0.0))


def test_custom_goal_margin(make_world):
    sim = Simulator(make_world(), goal_margin_m=3.0)
    assert sim.at_goal(Pose(10.0, 17.1, 0.0))
    assert not sim.at_goal(Pose(10.0, 16.9, 0.0))


# -- sensor noise ----------------------------------------------------------------------


def test_noise_free_by_default(default_world):
    sim = Simulator(default_world, seed=0)
    np.testing.assert_array_equal(sim.scan(), sim.scan())
    assert sim.bearing_deg == sim.bearing_deg


def noisy_and_exact(world: World, seed: int, pose: Pose | None = None, **lidar):
    """A scan with the given lidar options next to the exact scan from the same pose."""
    sim, exact = Simulator(world, seed=seed, lidar=LidarConfig(**lidar)), Simulator(world)
    if pose is not None:
        sim.reset(pose=pose)
        exact.reset(pose=pose)
    return sim.scan(), exact.scan()


def test_lidar_noise_is_seeded_and_plausible(make_world):
    # Walls and a few boxes at 0.5 to 5 m so both parts of the noise model show.
    world = make_world(
        [(10.0, 10.8, 2.0, 0.6), (7.0, 12.0, 1.0, 1.0), (13.0, 13.0, 1.0, 1.0)], width=14.0
    )
    pose = Pose(10.0, 10.0, math.pi / 2)
    a, exact = noisy_and_exact(world, 3, pose, noise=True)
    b, _ = noisy_and_exact(world, 3, pose, noise=True)
    c, _ = noisy_and_exact(world, 4, pose, noise=True)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    both = np.isfinite(a) & np.isfinite(exact)
    assert both.sum() > 300
    sigma = np.where(exact[both] <= 1.0, 0.01, 0.01 * exact[both])
    z = (a[both] - exact[both]) / sigma
    assert np.abs(z).max() < 6.0
    assert 0.8 < z.std() < 1.2
    assert abs(z.mean()) < 0.2


def test_each_noisy_scan_draws_fresh_noise(default_world):
    sim = Simulator(default_world, seed=2, lidar=LidarConfig(noise=True))
    exact = Simulator(default_world).scan()
    first, second = sim.scan(), sim.scan()
    finite = np.isfinite(first) & np.isfinite(second) & np.isfinite(exact)
    assert finite.sum() > 50
    assert not np.array_equal(first[finite], second[finite])
    five_sigma = 5 * np.maximum(0.01, 0.01 * exact[finite])
    assert np.all(np.abs(first[finite] - exact[finite]) < five_sigma)
    assert np.all(np.abs(second[finite] - exact[finite]) < five_sigma)


def test_lidar_dropouts_are_nan_at_about_the_asked_rate(default_world):
    a, exact = noisy_and_exact(default_world, 1, dropout_prob=0.2)
    b, _ = noisy_and_exact(default_world, 1, dropout_prob=0.2)
    np.testing.assert_array_equal(a, b)
    dropped = np.isnan(a)
    assert 0.12 < dropped.mean() < 0.28
    np.testing.assert_array_equal(a[~dropped], exact[~dropped])


def test_a_noisy_lidar_needs_a_generator(default_world):
    from selfnav import Lidar

    lidar = Lidar(default_world.obstacles, LidarConfig(noise=True))
    with pytest.raises(ValueError, match="Generator"):
        lidar.scan(10.0, 2.0, 0.0)
    assert lidar.scan(10.0, 2.0, 0.0, np.random.default_rng(0)).shape == (667,)


def test_compass_noise_is_seeded_and_has_the_asked_spread(default_world):
    def readings(seed: int) -> np.ndarray:
        sim = Simulator(default_world, seed=seed, compass=CompassConfig(noise_std_deg=2.0))
        return np.array([sim.bearing_deg for _ in range(2000)])

    a, b, c = readings(7), readings(7), readings(8)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    error = (a + 180.0) % 360.0 - 180.0  # true bearing is 0 (north)
    assert np.all((a >= 0) & (a < 360))
    assert 1.8 < error.std() < 2.2
    assert abs(error.mean()) < 0.2


def test_compass_config_rejects_negative_noise():
    with pytest.raises(ValueError, match="noise_std_deg"):
        CompassConfig(noise_std_deg=-1.0)


@pytest.mark.parametrize(
    "kwargs", [{"beams": 1}, {"fov_deg": 400.0}, {"dropout_prob": 1.5}, {"max_range_m": 0.0}]
)
def test_lidar_config_rejects_bad_values(kwargs):
    with pytest.raises(ValueError, match="LidarConfig"):
        LidarConfig(**kwargs)
