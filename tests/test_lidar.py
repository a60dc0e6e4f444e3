"""The lidar: exact ranges against closed forms, an independent ray caster, and properties.

Beam ``i`` points at ``angle_min + i * angle_increment`` counter-clockwise from the
robot's forward axis (REP 117 encoding: ``+inf`` no return, ``-inf`` too close).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from selfnav import Box, Lidar, LidarConfig, Pose, Simulator, StartZone, World

TOL = 1e-6
FORWARD = 333  # beam 333 of 667 is the robot's forward axis
NORTH = math.pi / 2


def angles_from_spec(config: LidarConfig | None = None) -> np.ndarray:
    """Beam angles from the LaserScan definition, worked out independently of the code."""
    config = config or LidarConfig()
    fov = math.radians(config.fov_deg)
    return -fov / 2 + np.arange(config.beams) * (fov / (config.beams - 1))


def scan(world: World, x: float, y: float, yaw: float, config: LidarConfig | None = None):
    return Lidar(world.obstacles, config or LidarConfig()).scan(x, y, yaw)


def yaw_pointing_beam(index: int, direction_rad: float) -> float:
    """The robot yaw that makes beam ``index`` point along world angle ``direction_rad``."""
    return direction_rad - angles_from_spec()[index]


def reference_ranges(world: World, x: float, y: float, yaw: float, config=None):
    """An independent caster (slab method per box, in the box's own frame).

    Returns the REP 117 ranges and a mask of beams too close to call: beams that
    clip a box corner within 1e-6 m of missing it, or that end within 1e-6 m of
    the maximum range. The robot must be inside the arena and outside every box.
    """
    config = config or LidarConfig()
    theta = yaw + angles_from_spec(config)
    dx, dy = np.cos(theta), np.sin(theta)
    with np.errstate(all="ignore"):
        tx = np.where(dx > 0, (world.width - x) / dx, np.where(dx < 0, -x / dx, np.inf))
        ty = np.where(dy > 0, (world.length - y) / dy, np.where(dy < 0, -y / dy, np.inf))
    best = np.minimum(tx, ty)
    ambiguous = np.zeros(config.beams, dtype=bool)
    for b in world.boxes:
        c, s = math.cos(b.yaw), math.sin(b.yaw)
        px, py = c * (x - b.x) + s * (y - b.y), -s * (x - b.x) + c * (y - b.y)
        ux, uy = c * dx + s * dy, -s * dx + c * dy
        t_near = np.full(config.beams, -np.inf)
        t_far = np.full(config.beams, np.inf)
        for p, u, half in ((px, ux, b.w / 2), (py, uy, b.h / 2)):
            with np.errstate(all="ignore"):
                t1, t2 = (-half - p) / u, (half - p) / u
            parallel = np.abs(u) < 1e-15
            lo = np.where(parallel, np.where(abs(p) <= half, -np.inf, np.inf), np.minimum(t1, t2))
            hi = np.where(parallel, np.where(abs(p) <= half, np.inf, -np.inf), np.maximum(t1, t2))
            t_near, t_far = np.maximum(t_near, lo), np.minimum(t_far, hi)
        hit = (t_near <= t_far) & (t_near > 0)
        best = np.where(hit, np.minimum(best, t_near), best)
        ambiguous |= (np.abs(t_far - t_near) < 1e-6) & (t_near > 0)
    ambiguous |= np.abs(best - config.max_range_m) < 1e-6
    ranges = np.where(best > config.max_range_m, np.inf, best)
    ranges = np.where(ranges < config.min_range_m, -np.inf, ranges)
    return ranges, ambiguous


def assert_ranges_close(actual, expected, mask=None, tol=TOL):
    actual, expected = np.asarray(actual), np.asarray(expected)
    keep = np.ones(actual.shape, dtype=bool) if mask is None else ~mask
    a, e = actual[keep], expected[keep]
    np.testing.assert_array_equal(np.isposinf(a), np.isposinf(e))
    np.testing.assert_array_equal(np.isneginf(a), np.isneginf(e))
    finite = np.isfinite(e)
    np.testing.assert_allclose(a[finite], e[finite], rtol=0, atol=tol)


# -- the beam layout ---------------------------------------------------------------------


def test_default_scanner_has_667_beams_over_240_degrees_to_5_6_m():
    cfg = LidarConfig()
    assert cfg.beams == 667
    assert cfg.max_range_m == pytest.approx(5.6)
    assert cfg.angle_min == pytest.approx(-2 * math.pi / 3, abs=1e-15)
    assert cfg.angle_increment == pytest.approx(math.radians(240) / 666, abs=1e-15)
    np.testing.assert_allclose(cfg.angles(), angles_from_spec(cfg), atol=1e-12)
    assert cfg.angles()[FORWARD] == pytest.approx(0.0, abs=1e-12)
    assert cfg.angles()[-1] == pytest.approx(2 * math.pi / 3, abs=1e-12)


def test_scan_has_one_range_per_beam(empty_world):
    ranges = scan(empty_world, 10, 10, 0.0)
    assert ranges.shape == (667,)
    assert ranges.dtype == np.float64


def test_nothing_in_range_reads_plus_inf(empty_world):
    ranges = scan(empty_world, 10, 10, NORTH)  # every wall is at least 10 m away
    assert np.all(np.isposinf(ranges))


def test_beams_count_counter_clockwise_so_high_indices_see_the_left(make_world):
    # Facing north, the robot's left is west: a box 2 m west must show up in beams > 333.
    world = make_world([(8.0, 10.0, 1.0, 1.0)])
    ranges = scan(world, 10, 10, NORTH)
    left_beam = int(np.argmin(np.abs(angles_from_spec() - math.pi / 2)))
    right_beam = int(np.argmin(np.abs(angles_from_spec() + math.pi / 2)))
    assert math.isfinite(ranges[left_beam])
    assert ranges[left_beam] == pytest.approx(
        1.5 / math.cos(angles_from_spec()[left_beam] - math.pi / 2), abs=TOL
    )
    assert np.all(np.isposinf(ranges[:FORWARD]))
    assert np.isposinf(ranges[right_beam])


# -- closed forms in hand-built worlds ------------------------------------------------------


def test_axis_aligned_box_face_ahead(make_world):
    # Box face y = 12 between x = 9 and 11; robot at (10, 10) facing north.
    world = make_world([(10.0, 12.5, 2.0, 1.0)])
    ranges = scan(world, 10, 10, NORTH)
    theta = angles_from_spec()
    on_face = np.abs(2.0 * np.tan(theta)) < 1.0 - 1e-9
    assert on_face.sum() > 100
    np.testing.assert_allclose(ranges[on_face], 2.0 / np.cos(theta[on_face]), rtol=0, atol=TOL)
    assert ranges[FORWARD] == pytest.approx(2.0, abs=TOL)


def test_box_side_faces_seen_at_an_angle(make_world):
    # Robot at (10, 10) facing east; box occupying x in [12, 13], y in [10.5, 11.5].
    world = make_world([(12.5, 11.0, 1.0, 1.0)])
    ranges = scan(world, 10, 10, 0.0)
    theta = angles_from_spec()
    # Beams through the near face x = 12 hit at 2 / cos(theta) when 0.5 <= 2 tan(theta) <= 1.5.
    lateral = 2.0 * np.tan(theta)
    face = (lateral > 0.5 + 1e-9) & (lateral < 1.5 - 1e-9) & (np.abs(theta) < math.pi / 2)
    assert face.sum() > 20
    np.testing.assert_allclose(ranges[face], 2.0 / np.cos(theta[face]), rtol=0, atol=TOL)


def test_walls_ahead_and_behind_the_robot(empty_world):
    # 3 m from the north wall, facing it.
    ranges = scan(empty_world, 10, 17, NORTH)
    theta = angles_from_spec()
    near_forward = np.abs(theta) < math.radians(30)
    np.testing.assert_allclose(
        ranges[near_forward], 3.0 / np.cos(theta[near_forward]), rtol=0, atol=TOL
    )
    # 0.5 m from the south wall, facing away: the outermost beams (+-120 deg) look back
    # 30 deg below the horizontal and meet it at 0.5 / sin(30 deg) = 1.0 m.
    ranges = scan(empty_world, 10, 0.5, NORTH)
    assert ranges[0] == pytest.approx(1.0, abs=TOL)
    assert ranges[-1] == pytest.approx(1.0, abs=TOL)


def test_east_and_west_walls(empty_world):
    ranges = scan(empty_world, 1.5, 10, math.pi)  # facing west, 1.5 m from the west wall
    assert ranges[FORWARD] == pytest.approx(1.5, abs=TOL)
    ranges = scan(empty_world, 16.0, 10, 0.0)  # facing east, 4 m from the east wall
    assert ranges[FORWARD] == pytest.approx(4.0, abs=TOL)


def test_beam_straight_into_an_arena_corner(empty_world):
    # From (17, 17) a beam at 45 deg meets the north-east corner (20, 20) at 3 sqrt(2) m.
    for index in (FORWARD, 100, 600):
        yaw = yaw_pointing_beam(index, math.pi / 4)
        ranges = scan(empty_world, 17, 17, yaw)
        assert ranges[index] == pytest.approx(3 * math.sqrt(2), abs=TOL)


def test_beam_straight_into_a_box_vertex(make_world):
    # Box x in [11, 12], y in [12, 13]; from (10, 10) the vertex (11, 12) is sqrt(5) away.
    world = make_world([(11.5, 12.5, 1.0, 1.0)])
    yaw = yaw_pointing_beam(FORWARD, math.atan2(2.0, 1.0))
    assert scan(world, 10, 10, yaw)[FORWARD] == pytest.approx(math.sqrt(5), abs=TOL)


def test_beam_straight_into_a_rotated_box_vertex(make_world):
    # A unit box turned 45 deg about (10, 13) shows its lowest vertex at y = 13 - sqrt(2)/2.
    world = make_world([(10.0, 13.0, 1.0, 1.0, math.pi / 4)])
    ranges = scan(world, 10, 10, NORTH)
    a = math.sqrt(2) / 2
    assert ranges[FORWARD] == pytest.approx(3 - a, abs=TOL)
    # Beams to the right of forward (clockwise angle phi) hit the lower-right edge
    # y = x + 3 - a (x, y relative to the robot) at t = (3 - a) / (cos phi - sin phi).
    phi = -angles_from_spec()[FORWARD - 30 : FORWARD]
    expected = (3 - a) / (np.cos(phi) - np.sin(phi))
    hit_x = expected * np.sin(phi)
    assert np.all(hit_x < a)  # still on that edge
    np.testing.assert_allclose(ranges[FORWARD - 30 : FORWARD], expected, rtol=0, atol=TOL)


def test_rotated_box_matches_its_closed_form(make_world):
    # Box centred 3 m ahead, yawed 30 deg: the forward beam hits where the line x = 0
    # (robot frame) meets the nearest face, which is at distance 3 - (h/2) / cos(30 deg).
    yaw_box = math.radians(30)
    world = make_world([(10.0, 13.0, 2.0, 1.0, yaw_box)])
    ranges = scan(world, 10, 10, NORTH)
    assert ranges[FORWARD] == pytest.approx(3 - 0.5 / math.cos(yaw_box), abs=TOL)


def test_beam_grazing_along_a_box_edge_hits_its_near_vertex(make_world):
    # The box's west edge lies on x = 10, exactly along the forward beam from (10, 10).
    world = make_world([(10.5, 12.5, 1.0, 1.0)])
    assert scan(world, 10, 10, NORTH)[FORWARD] == pytest.approx(2.0, abs=TOL)


def test_beam_parallel_to_an_edge_just_beside_it_passes(make_world):
    # Box A's west edge lies on x = 10; box B's south face is at y = 15 behind it.
    world = make_world([(10.5, 12.5, 1.0, 1.0), (10.0, 15.5, 2.0, 1.0)])
    assert scan(world, 10 + 1e-6, 10, NORTH)[FORWARD] == pytest.approx(2.0, abs=TOL)
    # 1e-6 m west of the edge line, the beam slips past box A and meets box B.
    assert scan(world, 10 - 1e-6, 10, NORTH)[FORWARD] == pytest.approx(5.0, abs=TOL)


def test_box_touching_the_bumper_reads_exactly_0_30(make_world):
    # Box's south face at y = 10.30: it touches a 0.30 m bumper centred at (10, 10).
    world = make_world([(10.0, 10.8, 1.0, 1.0)])
    assert scan(world, 10, 10, NORTH)[FORWARD] == pytest.approx(0.30, abs=TOL)
    assert world.clearance(np.array([[10.0, 10.0]]))[0] == pytest.approx(0.30, abs=1e-12)


def test_simulator_scan_matches_the_lidar(make_world):
    world = make_world([(10.0, 12.5, 2.0, 1.0), (7.0, 9.0, 0.5, 0.5, 0.4)])
    sim = Simulator(world, seed=0)
    sim.reset(pose=Pose(10, 10, NORTH))
    np.testing.assert_array_equal(sim.scan(), scan(world, 10, 10, NORTH))
    expected, mask = reference_ranges(world, 10, 10, NORTH)
    assert_ranges_close(sim.scan(), expected, mask)


def test_beyond_max_range_reads_plus_inf_and_within_reads_the_distance(empty_world):
    assert scan(empty_world, 10, 20 - 5.5, NORTH)[FORWARD] == pytest.approx(5.5, abs=TOL)
    assert np.isposinf(scan(empty_world, 10, 20 - 5.7, NORTH)[FORWARD])


def test_closer_than_min_range_reads_minus_inf(make_world):
    world = make_world([(10.0, 10.51, 1.0, 1.0)])  # face 0.01 m ahead, under 0.02 m
    ranges = scan(world, 10, 10, NORTH)
    assert np.isneginf(ranges[FORWARD])


def test_custom_scanner_geometry(empty_world):
    cfg = LidarConfig(beams=5, fov_deg=180.0, max_range_m=30.0)
    ranges = scan(empty_world, 4, 10, NORTH, cfg)  # beams at -90, -45, 0, 45, 90 deg
    expected = [16.0, 10 * math.sqrt(2), 10.0, 4 * math.sqrt(2), 4.0]
    np.testing.assert_allclose(ranges, expected, rtol=0, atol=TOL)


def test_generated_arena_matches_the_reference_caster(default_world, rotated_world):
    rng = np.random.default_rng(7)
    for world in (default_world, rotated_world):
        lidar = Lidar(world.obstacles)
        checked = 0
        while checked < 25:
            x, y = rng.uniform(0.5, world.width - 0.5), rng.uniform(0.5, world.length - 0.5)
            if world.clearance(np.array([[x, y]]))[0] < 0.05:
                continue
            yaw = rng.uniform(-math.pi, math.pi)
            expected, mask = reference_ranges(world, x, y, yaw)
            assert_ranges_close(lidar.scan(x, y, yaw), expected, mask)
            checked += 1


def test_scan_many_equals_one_scan_at_a_time(default_world):
    rng = np.random.default_rng(3)
    poses = np.column_stack(
        [rng.uniform(1, 19, 40), rng.uniform(1, 99, 40), rng.uniform(-math.pi, math.pi, 40)]
    )
    lidar = Lidar(default_world.obstacles)
    many = lidar.scan_many(poses)
    assert many.shape == (40, 667)
    for pose, row in zip(poses, many, strict=True):
        np.testing.assert_array_equal(row, lidar.scan(*pose))
    sim = Simulator(default_world, seed=0)
    np.testing.assert_array_equal(sim.scan_many(poses), many)


def test_scan_many_rejects_poses_of_the_wrong_shape(default_world):
    with pytest.raises(ValueError, match=r"\(n, 3\)"):
        Lidar(default_world.obstacles).scan_many(np.zeros((4, 2)))


# -- properties ------------------------------------------------------------------------

SIDE = 12.0
box_strategy = st.tuples(
    st.floats(2.0, SIDE - 2.0),
    st.floats(2.0, SIDE - 2.0),
    st.floats(0.1, 2.0),
    st.floats(0.1, 2.0),
    st.floats(-math.pi, math.pi),
)
pose_strategy = st.tuples(
    st.floats(0.6, SIDE - 0.6), st.floats(0.6, SIDE - 0.6), st.floats(-math.pi, math.pi)
)


def small_world(boxes) -> World:
    return World(SIDE, SIDE, tuple(Box(*b) for b in boxes), (StartZone(0.3, 0.3, 0.2),))


def outside_boxes(world: World, x: float, y: float) -> bool:
    return bool(world.clearance(np.array([[x, y]]))[0] > 1e-3)


@settings(max_examples=60, deadline=None)
@given(boxes=st.lists(box_strategy, max_size=6), pose=pose_strategy)
def test_random_worlds_match_the_reference_caster(boxes, pose):
    world = small_world(boxes)
    assume(outside_boxes(world, pose[0], pose[1]))
    expected, mask = reference_ranges(world, *pose)
    assert_ranges_close(scan(world, *pose), expected, mask)


@settings(max_examples=60, deadline=None)
@given(boxes=st.lists(box_strategy, max_size=5), extra=box_strategy, pose=pose_strategy)
def test_adding_a_box_never_lengthens_a_range(boxes, extra, pose):
    before = scan(small_world(boxes), *pose)
    after = scan(small_world([*boxes, extra]), *pose)
    # -inf < finite < +inf, so a plain comparison covers REP 117's encodings; NaN never occurs.
    assert not np.isnan(before).any() and not np.isnan(after).any()
    assert np.all(after <= before + 1e-12)


@settings(max_examples=60, deadline=None)
@given(
    boxes=st.lists(box_strategy, min_size=1, max_size=6),
    pose=pose_strategy,
    beam=st.integers(0, 666),
    fraction=st.floats(0.0, 0.95),
)
def test_moving_along_a_beam_shortens_it_by_the_distance_moved(boxes, pose, beam, fraction):
    world = small_world(boxes)
    x, y, yaw = pose
    assume(outside_boxes(world, x, y))
    _, mask = reference_ranges(world, x, y, yaw)
    r = scan(world, x, y, yaw)[beam]
    assume(math.isfinite(r) and r > 0.1 and not mask[beam])
    d = fraction * (r - 0.05)
    direction = yaw + angles_from_spec()[beam]
    moved = scan(world, x + d * math.cos(direction), y + d * math.sin(direction), yaw)
    assert moved[beam] == pytest.approx(r - d, abs=TOL)


@settings(max_examples=40, deadline=None)
@given(boxes=st.lists(box_strategy, max_size=6), pose=pose_strategy, turns=st.integers(1, 3))
def test_turning_world_and_robot_together_leaves_ranges_unchanged(boxes, pose, turns):
    # Rotate everything by a multiple of 90 deg about the square arena's centre.
    world = small_world(boxes)
    x, y, yaw = pose
    assume(outside_boxes(world, x, y))
    _, mask = reference_ranges(world, x, y, yaw)
    a = turns * math.pi / 2
    c, s = round(math.cos(a)), round(math.sin(a))
    half = SIDE / 2

    def turn(px, py):
        return half + c * (px - half) - s * (py - half), half + s * (px - half) + c * (py - half)

    turned = small_world([(*turn(bx, by), w, h, byaw + a) for bx, by, w, h, byaw in boxes])
    assert_ranges_close(scan(turned, *turn(x, y), yaw + a), scan(world, x, y, yaw), mask)


@settings(max_examples=40, deadline=None)
@given(boxes=st.lists(box_strategy, max_size=6), pose=pose_strategy)
def test_mirroring_the_world_reverses_the_beam_order(boxes, pose):
    # Reflect x -> SIDE - x: yaws flip to pi - yaw and beam i trades places with beam 666 - i.
    world = small_world(boxes)
    x, y, yaw = pose
    assume(outside_boxes(world, x, y))
    _, mask = reference_ranges(world, x, y, yaw)
    mirrored = small_world([(SIDE - bx, by, w, h, -byaw) for bx, by, w, h, byaw in boxes])
    ranges = scan(mirrored, SIDE - x, y, math.pi - yaw)[::-1]
    assert_ranges_close(ranges, scan(world, x, y, yaw), mask)


def test_the_culling_atan2_stays_within_its_bound():
    """The caster's exactness rests on this bound: every angle it culls by is widened by it."""
    from selfnav.sim.lidar import _ATAN_BOUND, _cull_atan2

    rng = np.random.default_rng(0)
    angle = rng.uniform(-np.pi, np.pi, 20000)
    radius = rng.uniform(1e-6, 50.0, angle.size)
    xs, ys = radius * np.cos(angle), radius * np.sin(angle)
    axes = [(0.0, 1.0), (1.0, 0.0), (0.0, -1.0), (-1.0, 0.0), (-1.0, -0.0), (1.0, 1.0)]
    gaps = [_cull_atan2(y, x) - math.atan2(y, x) for x, y in [*zip(xs, ys, strict=True), *axes]]
    # -0.0 gives +pi where atan2 gives -pi: the same direction, as the caster wraps it.
    worst = max(abs((g + math.pi) % (2 * math.pi) - math.pi) for g in gaps)
    assert worst < _ATAN_BOUND / 4
