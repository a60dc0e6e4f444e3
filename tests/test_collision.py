"""Bumper contact along the whole motion, and the world's clearance queries.

The circular bumper (radius 0.30 m) collides when it touches anything anywhere
along a move; the step then ends where it first touched.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from selfnav import Decision, Move, Pose, RobotConfig, Simulator, StartZone, World
from selfnav.sim.kinematics import advance

BUMPER = 0.30
TURN_RAD = math.radians(20.4)
TURN_RADIUS_M = 0.34 / TURN_RAD


def clearance_at(world: World, pose: Pose) -> float:
    return float(world.clearance(np.array([[pose.x, pose.y]]))[0])


def placed(sim: Simulator, x: float, y: float, yaw: float) -> Simulator:
    sim.reset(pose=Pose(x, y, yaw))
    return sim


def arc_points(x, y, yaw, linear, angular, s):
    """Points at arc lengths ``s`` along a move, from the circle's equation."""
    if abs(angular) < 1e-12:
        return np.column_stack([x + s * math.cos(yaw), y + s * math.sin(yaw)])
    k = angular / linear
    theta = yaw + k * s
    return np.column_stack(
        [x + (np.sin(theta) - math.sin(yaw)) / k, y - (np.cos(theta) - math.cos(yaw)) / k]
    )


# -- straight moves -------------------------------------------------------------------


def test_box_ahead_stops_the_robot_where_the_bumper_meets_it(make_world):
    # West face at x = 5.5: the bumper touches it after 0.5 - 0.3 = 0.2 m.
    world = make_world([(6.0, 5.0, 1.0, 1.0)])
    r = placed(Simulator(world), 5.0, 5.0, 0.0).step(Decision.STRAIGHT)
    assert r.collided
    assert r.path_length_m == pytest.approx(0.2, abs=1e-9)
    assert (r.pose.x, r.pose.y, r.pose.yaw) == pytest.approx((5.2, 5.0, 0.0), abs=1e-9)
    assert clearance_at(world, r.pose) == pytest.approx(BUMPER, abs=1e-6)


def test_box_the_end_pose_clears_but_the_straight_path_crosses(make_world):
    # A 2 cm box 0.29 m left of the path's middle: start and end are 0.36 m from it.
    world = make_world([(5.225, 5.30, 0.02, 0.02)])
    start, end = Pose(5.0, 5.0, 0.0), Pose(5.45, 5.0, 0.0)
    assert clearance_at(world, start) > 0.35 and clearance_at(world, end) > 0.35
    r = placed(Simulator(world), 5.0, 5.0, 0.0).step(Decision.STRAIGHT)
    assert r.collided
    # First contact with the corner (5.215, 5.29): (5.215 - x)^2 + 0.29^2 = 0.3^2.
    expected = 0.215 - math.sqrt(BUMPER**2 - 0.29**2)
    assert r.path_length_m == pytest.approx(expected, abs=1e-9)
    assert r.pose.x == pytest.approx(5.0 + expected, abs=1e-9)
    assert clearance_at(world, r.pose) == pytest.approx(BUMPER, abs=1e-6)


def test_near_miss_at_0_31_m_does_not_collide(make_world):
    world = make_world([(5.225, 5.32, 0.02, 0.02)])  # its south face lies 0.31 m from the path
    r = placed(Simulator(world), 5.0, 5.0, 0.0).step(Decision.STRAIGHT)
    assert not r.collided
    assert r.path_length_m == pytest.approx(0.45, abs=1e-12)
    assert (r.pose.x, r.pose.y) == pytest.approx((5.45, 5.0), abs=1e-12)


@pytest.mark.parametrize(
    ("x", "y", "yaw", "expected_stop"),
    [
        (10.0, 19.5, math.pi / 2, (10.0, 19.7)),  # north wall
        (10.0, 0.5, -math.pi / 2, (10.0, 0.3)),  # south wall
        (19.5, 10.0, 0.0, (19.7, 10.0)),  # east wall
        (0.5, 10.0, math.pi, (0.3, 10.0)),  # west wall
    ],
)
def test_walls_stop_the_robot_0_30_m_short(empty_world, x, y, yaw, expected_stop):
    r = placed(Simulator(empty_world), x, y, yaw).step(Decision.STRAIGHT)
    assert r.collided
    assert r.path_length_m == pytest.approx(0.2, abs=1e-9)
    assert (r.pose.x, r.pose.y) == pytest.approx(expected_stop, abs=1e-9)


def test_driving_diagonally_into_a_corner(empty_world):
    # From (19.5, 19.5) heading north-east, the bumper meets both walls at once at 19.7.
    r = placed(Simulator(empty_world), 19.5, 19.5, math.pi / 4).step(Decision.STRAIGHT)
    assert r.collided
    assert r.path_length_m == pytest.approx(0.2 * math.sqrt(2), abs=1e-9)


# -- arcs ------------------------------------------------------------------------------


def test_small_box_touched_only_mid_arc_counts_with_the_contact_located(make_world):
    # A 2 cm box just outside the middle of a left turn from (5, 5) facing east.
    centre = np.array([5.0, 5.0 + TURN_RADIUS_M])
    phi = -math.pi / 2 + TURN_RAD / 2  # direction, seen from the turn centre, of mid-arc
    n = np.array([math.cos(phi), math.sin(phi)])
    box_centre = centre + (TURN_RADIUS_M + 0.29 + 0.01) * n
    world = make_world([(*box_centre, 0.02, 0.02, phi)])
    move = RobotConfig().moves[Decision.LEFT]
    start = Pose(5.0, 5.0, 0.0)
    middle, end = advance(start, move, 0.5), advance(start, move)
    assert clearance_at(world, start) > 0.33 and clearance_at(world, end) > 0.33
    assert clearance_at(world, middle) == pytest.approx(0.29, abs=1e-9)

    r = placed(Simulator(world), 5.0, 5.0, 0.0).step(Decision.LEFT)
    assert r.collided
    assert 0.0 < r.path_length_m < 0.5 * 0.34
    assert clearance_at(world, r.pose) == pytest.approx(BUMPER, abs=1e-6)
    # The contact pose is on the arc, where the arc length says it should be.
    assert math.hypot(r.pose.x - centre[0], r.pose.y - centre[1]) == pytest.approx(
        TURN_RADIUS_M, abs=1e-9
    )
    assert r.pose.yaw == pytest.approx(r.path_length_m / TURN_RADIUS_M, abs=1e-9)
    # And it is the first contact: every point before it is clear.
    s = np.linspace(0.0, r.path_length_m, 200)[:-1]
    before = world.clearance(arc_points(5.0, 5.0, 0.0, 0.34, TURN_RAD, s))
    assert before.min() > BUMPER


def test_rotated_box_corner_touched_mid_arc_at_the_closed_form_point(make_world):
    # A diamond (square turned 45 deg to the path) points a vertex V at mid-arc from 0.29 m.
    centre = np.array([5.0, 5.0 + TURN_RADIUS_M])
    phi = -math.pi / 2 + TURN_RAD / 2
    n = np.array([math.cos(phi), math.sin(phi)])
    vertex = centre + (TURN_RADIUS_M + 0.29) * n
    half_diagonal = 0.1 * math.sqrt(2)
    world = make_world([(*(vertex + half_diagonal * n), 0.2, 0.2, phi + math.pi / 4)])
    r = placed(Simulator(world), 5.0, 5.0, 0.0).step(Decision.LEFT)
    assert r.collided
    # Contact where |P - V| = 0.3 with P on the turn circle (law of cosines).
    a, b = TURN_RADIUS_M, TURN_RADIUS_M + 0.29
    delta = math.acos((a * a + b * b - BUMPER**2) / (2 * a * b))
    assert r.path_length_m == pytest.approx(TURN_RADIUS_M * (TURN_RAD / 2 - delta), abs=1e-9)
    assert clearance_at(world, r.pose) == pytest.approx(BUMPER, abs=1e-6)


def test_near_miss_mid_arc_at_0_31_m_does_not_collide(make_world):
    centre = np.array([5.0, 5.0 + TURN_RADIUS_M])
    phi = -math.pi / 2 + TURN_RAD / 2
    n = np.array([math.cos(phi), math.sin(phi)])
    box_centre = centre + (TURN_RADIUS_M + 0.31 + 0.01) * n
    world = make_world([(*box_centre, 0.02, 0.02, phi)])
    r = placed(Simulator(world), 5.0, 5.0, 0.0).step(Decision.LEFT)
    assert not r.collided
    assert r.path_length_m == pytest.approx(0.34, abs=1e-12)
    assert r.pose == advance(Pose(5.0, 5.0, 0.0), RobotConfig().moves[Decision.LEFT])


def test_right_turn_into_a_wall_stops_at_the_closed_form_arc_length(empty_world):
    # Facing east 0.4 m from the east wall and turning right: x(s) = x0 + R sin(s / R)
    # reaches 19.7 at s = R asin(0.1 / R).
    r = placed(Simulator(empty_world), 19.6, 10.0, 0.0).step(Decision.RIGHT)
    assert r.collided
    assert r.path_length_m == pytest.approx(
        TURN_RADIUS_M * math.asin(0.1 / TURN_RADIUS_M), abs=1e-9
    )
    assert r.pose.x == pytest.approx(19.7, abs=1e-9)
    assert r.pose.y < 10.0


# -- the start pose --------------------------------------------------------------------


def test_start_pose_already_touching_counts_as_a_collision(make_world):
    world = make_world([(5.0, 5.8, 1.0, 1.0)])  # south face exactly 0.30 m from (5, 5)
    sim = Simulator(world)
    for decision in Decision:
        for yaw in (-math.pi / 2, 0.0, math.pi / 2):  # even driving away from it
            ends, collided, lengths = sim.step_many([[5.0, 5.0, yaw]], [int(decision)])
            assert collided[0]
            assert lengths[0] == 0.0
            np.testing.assert_array_equal(ends[0], [5.0, 5.0, yaw])


def test_start_pose_inside_a_box_counts_as_a_collision(make_world):
    world = make_world([(5.0, 5.0, 1.0, 1.0)])
    _, collided, lengths = Simulator(world).step_many([[5.0, 5.0, 0.0]], [1])
    assert collided[0] and lengths[0] == 0.0


def test_a_free_start_does_not_collide_in_open_space(empty_world):
    sim = Simulator(empty_world)
    for decision in Decision:
        r = placed(sim, 10.0, 10.0, 0.3).step(decision)
        assert not r.collided
        assert r.path_length_m == pytest.approx(RobotConfig().moves[decision].linear_m)


# -- step and step_many, against each other and against sampling the path --------------


def free_poses(world: World, n: int, rng: np.random.Generator) -> np.ndarray:
    poses = []
    while len(poses) < n:
        x, y = rng.uniform(0.3, world.width - 0.3), rng.uniform(0.3, world.length - 0.3)
        if world.is_free((x, y), BUMPER):
            poses.append((x, y, rng.uniform(-math.pi, math.pi)))
    return np.array(poses)


def test_step_and_step_many_agree(default_world):
    rng = np.random.default_rng(11)
    poses = free_poses(default_world, 150, rng)
    decisions = rng.integers(1, 4, len(poses))
    sim = Simulator(default_world)
    ends, collided, lengths = sim.step_many(poses, decisions)
    for pose, d, end, hit, length in zip(poses, decisions, ends, collided, lengths, strict=True):
        r = placed(sim, *pose).step(int(d))
        np.testing.assert_allclose(r.pose.as_array(), end, rtol=0, atol=1e-12)
        assert r.collided == bool(hit)
        assert r.path_length_m == pytest.approx(float(length), abs=1e-12)
        assert r.start == Pose(*pose)
        assert r.decision == d


def test_step_many_leaves_the_simulator_robot_where_it_was(default_world):
    sim = Simulator(default_world)
    before = sim.pose
    sim.step_many(free_poses(default_world, 5, np.random.default_rng(0)), [1, 2, 3, 1, 2])
    assert sim.pose == before


@pytest.mark.parametrize("world_name", ["default_world", "rotated_world"])
def test_swept_collision_matches_finely_sampled_paths(world_name, request):
    world = request.getfixturevalue(world_name)
    rng = np.random.default_rng(5)
    # Start near boxes so that many moves collide.
    boxes = np.array([[b.x, b.y] for b in world.boxes])
    picks = boxes[rng.integers(len(boxes), size=3000)] + rng.uniform(-1.2, 1.2, (3000, 2))
    picks = picks[world.clearance(picks) > BUMPER + 1e-3][:300]
    poses = np.column_stack([picks, rng.uniform(-math.pi, math.pi, len(picks))])
    moves = RobotConfig().moves
    sim = Simulator(world)
    collisions = 0
    for decision in Decision:
        ends, collided, lengths = sim.step_many(poses, np.full(len(poses), int(decision)))
        move = moves[decision]
        s = np.linspace(0.0, move.linear_m, 401)
        for pose, end, hit, length in zip(poses, ends, collided, lengths, strict=True):
            path = arc_points(*pose, move.linear_m, move.angular_rad, s)
            gaps = world.clearance(path)
            if abs(gaps.min() - BUMPER) < 1e-4:
                continue  # a graze too close to call by sampling
            assert bool(hit) == bool(gaps.min() <= BUMPER)
            if hit:
                collisions += 1
                k = int(np.argmax(gaps <= BUMPER))
                assert s[max(k - 1, 0)] - 1e-9 <= length <= s[k] + 1e-9
                assert clearance_at(world, Pose(*end)) == pytest.approx(BUMPER, abs=1e-6)
            else:
                assert length == pytest.approx(move.linear_m, abs=1e-12)
                np.testing.assert_allclose(end[:2], path[-1], rtol=0, atol=1e-9)
    assert collisions > 50  # the check really exercised contacts


# -- clearance and is_free -------------------------------------------------------------


def closed_form_clearance(world: World, x: float, y: float) -> float:
    """Distance to the nearest wall or box, each box handled in its own frame."""
    best = min(x, world.width - x, y, world.length - y)
    for b in world.boxes:
        c, s = math.cos(b.yaw), math.sin(b.yaw)
        lx, ly = c * (x - b.x) + s * (y - b.y), -s * (x - b.x) + c * (y - b.y)
        dx, dy = max(abs(lx) - b.w / 2, 0.0), max(abs(ly) - b.h / 2, 0.0)
        best = min(best, math.hypot(dx, dy))
    return best


CLEARANCE_BOXES = [
    (5.0, 5.0, 1.0, 2.0, 0.0),
    (12.0, 8.0, 2.0, 0.5, 0.6),
    (8.0, 14.0, 0.4, 0.4, -1.1),
]


@settings(max_examples=100, deadline=None)
@given(x=st.floats(0.0, 20.0), y=st.floats(0.0, 20.0))
def test_clearance_matches_the_closed_form(make_world, x, y):
    world = make_world(CLEARANCE_BOXES)
    got = world.clearance(np.array([[x, y]]))[0]
    assert got == pytest.approx(closed_form_clearance(world, x, y), abs=1e-9)


def test_clearance_hand_values(make_world):
    world = make_world(CLEARANCE_BOXES)
    points = np.array([[5.0, 5.0], [6.5, 5.0], [6.5, 7.0], [10.0, 10.0], [0.1, 19.0]])
    expected = [0.0, 1.0, math.hypot(1.0, 1.0), closed_form_clearance(world, 10.0, 10.0), 0.1]
    np.testing.assert_allclose(world.clearance(points), expected, rtol=0, atol=1e-12)


def test_clearance_rejects_points_of_the_wrong_shape(empty_world):
    with pytest.raises(ValueError, match=r"\(n, 2\)"):
        empty_world.clearance(np.zeros(3))


def test_is_free_needs_room_for_the_whole_bumper(make_world):
    world = make_world([(5.0, 5.0, 1.0, 1.0)])  # east face at x = 5.5
    assert world.is_free(Pose(5.5 + BUMPER + 1e-6, 5.0, 0.0))
    assert not world.is_free(Pose(5.5 + BUMPER - 1e-6, 5.0, 0.0))
    assert not world.is_free(Pose(5.0, 5.0, 0.0))  # inside the box
    assert world.is_free((0.31, 10.0))  # tuples work too
    assert not world.is_free((0.29, 10.0))  # the west wall
    assert world.is_free((5.0, 6.0), radius_m=0.4)
    assert not world.is_free((5.0, 6.0), radius_m=0.6)


@pytest.mark.parametrize("point", [(-1.0, 5.0), (5.0, 25.0), (30.0, 30.0), (-0.5, -0.5)])
def test_points_outside_the_arena_are_not_free(empty_world, point):
    assert not empty_world.is_free(point)


# -- configuration and random worlds ---------------------------------------------------


def test_a_bigger_bumper_touches_sooner(make_world):
    world = make_world([(6.3, 5.0, 1.0, 1.0)])  # west face at x = 5.8
    small = placed(Simulator(world), 5.0, 5.0, 0.0).step(Decision.STRAIGHT)
    big_robot = RobotConfig(bumper_radius_m=0.5)
    big = placed(Simulator(world, robot=big_robot), 5.0, 5.0, 0.0).step(Decision.STRAIGHT)
    assert not small.collided
    assert big.collided
    assert big.path_length_m == pytest.approx(0.3, abs=1e-9)


def test_turning_on_the_spot_sweeps_nothing_with_a_centred_circle(make_world):
    world = make_world([(5.0, 5.81, 1.0, 1.0)])  # 0.31 m north of the robot
    moves = dict(RobotConfig().moves)
    moves[Decision.LEFT] = Move(0.0, math.pi / 2)
    sim = placed(Simulator(world, robot=RobotConfig(moves=moves)), 5.0, 5.0, 0.0)
    r = sim.step(Decision.LEFT)
    assert not r.collided
    assert r.path_length_m == 0.0
    assert (r.pose.x, r.pose.y, r.pose.yaw) == pytest.approx((5.0, 5.0, math.pi / 2), abs=1e-12)


SIDE = 12.0
CORNER_ZONE = (StartZone(0.5, 0.5, 0.2),)  # boxes below keep at least 1 m from it
small_boxes = st.lists(
    st.tuples(
        st.floats(2.5, SIDE - 2.5),
        st.floats(2.5, SIDE - 2.5),
        st.floats(0.02, 2.0),
        st.floats(0.02, 2.0),
        st.floats(-math.pi, math.pi),
    ),
    min_size=1,
    max_size=8,
)


@settings(max_examples=60, deadline=None)
@given(
    boxes=small_boxes,
    x=st.floats(1.0, SIDE - 1.0),
    y=st.floats(1.0, SIDE - 1.0),
    yaw=st.floats(-math.pi, math.pi),
    decision=st.sampled_from(list(Decision)),
)
def test_random_worlds_collide_exactly_when_a_sampled_path_touches(
    make_world, boxes, x, y, yaw, decision
):
    world = make_world(boxes, width=SIDE, length=SIDE, zones=CORNER_ZONE)
    move = RobotConfig().moves[decision]
    s = np.linspace(0.0, move.linear_m, 801)
    gaps = world.clearance(arc_points(x, y, yaw, move.linear_m, move.angular_rad, s))
    ends, collided, lengths = Simulator(world).step_many([[x, y, yaw]], [int(decision)])
    if gaps[0] <= BUMPER:  # touching at the start
        assert collided[0] and lengths[0] == 0.0
        return
    if abs(gaps.min() - BUMPER) < 1e-4:
        return  # a graze too close to call by sampling
    assert bool(collided[0]) == bool(gaps.min() <= BUMPER)
    if collided[0]:
        k = int(np.argmax(gaps <= BUMPER))
        assert s[k - 1] - 1e-9 <= lengths[0] <= s[k] + 1e-9
        assert clearance_at(world, Pose(*ends[0])) == pytest.approx(BUMPER, abs=1e-6)


@settings(max_examples=60, deadline=None)
@given(
    boxes=small_boxes,
    x=st.floats(1.0, SIDE - 1.0),
    y=st.floats(1.0, SIDE - 1.0),
    yaw=st.floats(-math.pi, math.pi),
    decision=st.sampled_from(list(Decision)),
)
def test_adding_a_box_never_lets_the_robot_drive_further(make_world, boxes, x, y, yaw, decision):
    fewer = Simulator(make_world(boxes[:-1], width=SIDE, length=SIDE, zones=CORNER_ZONE))
    more = Simulator(make_world(boxes, width=SIDE, length=SIDE, zones=CORNER_ZONE))
    pose, d = [[x, y, yaw]], [int(decision)]
    _, hit_fewer, length_fewer = fewer.step_many(pose, d)
    _, hit_more, length_more = more.step_many(pose, d)
    assert length_more[0] <= length_fewer[0] + 1e-12
    assert hit_more[0] or not hit_fewer[0]
