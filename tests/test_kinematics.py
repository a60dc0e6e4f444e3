"""Motion primitives: exact arcs, checked against the paper's figures and closed forms."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from selfnav import Decision, Move, Pose, RobotConfig
from selfnav.sim.kinematics import advance

EXACT = 1e-9
TURN_RAD = math.radians(20.4)
TURN_RADIUS_M = 0.34 / TURN_RAD


def distance(a: Pose, b: Pose) -> float:
    return math.hypot(a.x - b.x, a.y - b.y)


def yaw_difference(a: float, b: float) -> float:
    return math.remainder(a - b, 2 * math.pi)


def test_paper_moves_are_the_defaults():
    moves = RobotConfig().moves
    assert moves[Decision.STRAIGHT] == Move(0.45, 0.0)
    assert moves[Decision.LEFT].linear_m == pytest.approx(0.34, abs=EXACT)
    assert moves[Decision.LEFT].angular_rad == pytest.approx(TURN_RAD, abs=EXACT)
    assert moves[Decision.RIGHT].linear_m == pytest.approx(0.34, abs=EXACT)
    assert moves[Decision.RIGHT].angular_rad == pytest.approx(-TURN_RAD, abs=EXACT)


def test_a_decision_lasts_100_loops_of_32_ms():
    cfg = RobotConfig()
    assert cfg.loops == 100
    assert cfg.loop_period_s == pytest.approx(0.032)
    assert cfg.decision_period_s == pytest.approx(3.2, abs=EXACT)
    v, w = cfg.velocity(Decision.LEFT)
    assert v == pytest.approx(0.34 / 3.2, abs=EXACT)
    assert w == pytest.approx(TURN_RAD / 3.2, abs=EXACT)


def test_straight_drives_0_45_m_along_the_heading():
    yaw = 0.7
    end = advance(Pose(3.0, 4.0, yaw), RobotConfig().moves[Decision.STRAIGHT])
    assert end.x == pytest.approx(3.0 + 0.45 * math.cos(yaw), abs=EXACT)
    assert end.y == pytest.approx(4.0 + 0.45 * math.sin(yaw), abs=EXACT)
    assert end.yaw == pytest.approx(yaw, abs=EXACT)


def test_left_turn_changes_heading_by_20_4_deg_along_the_chord():
    start = Pose(0.0, 0.0, 0.0)
    end = advance(start, RobotConfig().moves[Decision.LEFT])
    chord = 2 * TURN_RADIUS_M * math.sin(math.radians(10.2))
    assert end.yaw == pytest.approx(TURN_RAD, abs=EXACT)
    assert distance(start, end) == pytest.approx(chord, abs=EXACT)
    # The chord leaves at half the heading change: 10.2 deg left of the start heading.
    assert end.x == pytest.approx(chord * math.cos(math.radians(10.2)), abs=EXACT)
    assert end.y == pytest.approx(chord * math.sin(math.radians(10.2)), abs=EXACT)


def test_right_turn_mirrors_the_left_turn():
    start = Pose(0.0, 0.0, 0.0)
    end = advance(start, RobotConfig().moves[Decision.RIGHT])
    chord = 2 * TURN_RADIUS_M * math.sin(math.radians(10.2))
    assert end.yaw == pytest.approx(-TURN_RAD, abs=EXACT)
    assert end.x == pytest.approx(chord * math.cos(math.radians(10.2)), abs=EXACT)
    assert end.y == pytest.approx(-chord * math.sin(math.radians(10.2)), abs=EXACT)


@pytest.mark.parametrize("yaw", [0.0, 1.0, -2.5, math.pi])
def test_left_increases_yaw_and_right_decreases_it(yaw):
    moves = RobotConfig().moves
    start = Pose(5.0, 5.0, yaw)
    left = advance(start, moves[Decision.LEFT])
    right = advance(start, moves[Decision.RIGHT])
    assert yaw_difference(left.yaw, yaw) == pytest.approx(TURN_RAD, abs=EXACT)
    assert yaw_difference(right.yaw, yaw) == pytest.approx(-TURN_RAD, abs=EXACT)
    # A left turn ends on the robot's left side of its start heading, a right one on its right.
    fwd = (math.cos(yaw), math.sin(yaw))

    def side(p: Pose) -> float:
        return fwd[0] * (p.y - start.y) - fwd[1] * (p.x - start.x)

    assert side(left) > 0 > side(right)


def test_yaw_stays_wrapped_into_minus_pi_to_pi():
    pose = Pose(0.0, 0.0, 3.1)
    end = advance(pose, RobotConfig().moves[Decision.LEFT])
    assert -math.pi < end.yaw <= math.pi
    assert end.yaw == pytest.approx(3.1 + TURN_RAD - 2 * math.pi, abs=EXACT)


@pytest.mark.parametrize("decision", [Decision.LEFT, Decision.RIGHT])
def test_eighteen_turns_one_way_come_back_near_the_start(decision):
    move = RobotConfig().moves[decision]
    start = Pose(10.0, 10.0, 0.3)
    sign = 1.0 if decision is Decision.LEFT else -1.0
    centre = (
        start.x - sign * TURN_RADIUS_M * math.sin(start.yaw),
        start.y + sign * TURN_RADIUS_M * math.cos(start.yaw),
    )
    pose = start
    for _ in range(18):
        pose = advance(pose, move)
        # Every turn ends on the same circle about the same centre.
        assert math.hypot(pose.x - centre[0], pose.y - centre[1]) == pytest.approx(
            TURN_RADIUS_M, abs=EXACT
        )
    # 18 x 20.4 = 367.2 deg: 7.2 deg past a full circle, a chord of 2 R sin(3.6 deg).
    expected = 2 * TURN_RADIUS_M * math.sin(math.radians(7.2 / 2))
    assert distance(start, pose) == pytest.approx(expected, abs=EXACT)
    assert yaw_difference(pose.yaw, start.yaw) == pytest.approx(sign * math.radians(7.2), abs=EXACT)
    assert distance(start, pose) < 0.13


def test_a_fraction_of_a_move_lies_on_its_arc():
    move = RobotConfig().moves[Decision.LEFT]
    start = Pose(0.0, 0.0, 0.0)
    assert advance(start, move, 0.0) == start
    half = advance(start, move, 0.5)
    phi = TURN_RAD / 2
    assert half.x == pytest.approx(TURN_RADIUS_M * math.sin(phi), abs=EXACT)
    assert half.y == pytest.approx(TURN_RADIUS_M * (1 - math.cos(phi)), abs=EXACT)
    assert half.yaw == pytest.approx(phi, abs=EXACT)


@settings(max_examples=80, deadline=None)
@given(
    x=st.floats(-50, 50),
    y=st.floats(-50, 50),
    yaw=st.floats(-math.pi, math.pi),
    linear=st.floats(0.0, 2.0),
    angular=st.floats(-3.0, 3.0),
    a=st.floats(0.0, 1.0),
    b=st.floats(0.0, 1.0),
)
def test_driving_part_of_an_arc_then_the_rest_equals_driving_it_whole(
    x, y, yaw, linear, angular, a, b
):
    # Arcs compose: a then b of the same move is a + b of it, which Euler steps would not give.
    move = Move(linear, angular)
    start = Pose(x, y, yaw)
    two_steps = advance(advance(start, move, a), move, b)
    one_step = advance(start, move, a + b)
    assert two_steps.x == pytest.approx(one_step.x, abs=EXACT)
    assert two_steps.y == pytest.approx(one_step.y, abs=EXACT)
    assert yaw_difference(two_steps.yaw, one_step.yaw) == pytest.approx(0.0, abs=EXACT)


@settings(max_examples=60, deadline=None)
@given(linear=st.floats(0.01, 2.0), angular=st.floats(-3.0, 3.0).filter(lambda w: abs(w) > 1e-3))
def test_arc_endpoint_matches_the_circle_formula(linear, angular):
    # From the origin facing east: x = sin(w) / k, y = (1 - cos(w)) / k with k = w / L.
    end = advance(Pose(0.0, 0.0, 0.0), Move(linear, angular))
    k = angular / linear
    assert end.x == pytest.approx(math.sin(angular) / k, abs=EXACT)
    assert end.y == pytest.approx((1 - math.cos(angular)) / k, abs=EXACT)


def test_tiny_turns_tend_to_a_straight_line():
    end = advance(Pose(0.0, 0.0, 0.0), Move(1.0, 1e-14))
    assert end.x == pytest.approx(1.0, abs=EXACT)
    assert end.y == pytest.approx(0.0, abs=EXACT)


def test_from_wheels_follows_the_differential_drive_formulas():
    # v = r (wl + wr) / 2, w = r (wr - wl) / b, each over loops * period seconds.
    r, b, loops, period = 0.05, 0.3, 50, 0.02
    speeds = {Decision.STRAIGHT: (2.0, 2.0), Decision.LEFT: (1.0, 3.0), Decision.RIGHT: (3.0, 1.0)}
    cfg = RobotConfig.from_wheels(r, b, speeds, loops=loops, loop_period_s=period)
    t = loops * period
    assert cfg.decision_period_s == pytest.approx(t)
    for decision, (wl, wr) in speeds.items():
        move = cfg.moves[decision]
        assert move.linear_m == pytest.approx(r * (wl + wr) / 2 * t, abs=EXACT)
        assert move.angular_rad == pytest.approx(r * (wr - wl) / b * t, abs=EXACT)
    assert cfg.moves[Decision.LEFT].angular_rad > 0 > cfg.moves[Decision.RIGHT].angular_rad


def test_from_wheels_defaults_are_the_paper_robot():
    cfg = RobotConfig.from_wheels()
    t = 100 * 0.032
    straight, left, right = (cfg.moves[d] for d in Decision)
    assert straight.linear_m == pytest.approx(0.1406 * 1.0 * t, abs=EXACT)
    assert straight.angular_rad == pytest.approx(0.0, abs=EXACT)
    assert left.linear_m == pytest.approx(0.1406 * 0.75 * t, abs=EXACT)
    assert left.angular_rad == pytest.approx(0.1406 * 0.5 / 0.632 * t, abs=EXACT)
    assert right.angular_rad == pytest.approx(-left.angular_rad, abs=EXACT)
    # The turn radius of a 0.5 / 1.0 rad/s turn is half the track times 3: 0.948 m.
    assert left.linear_m / left.angular_rad == pytest.approx(0.316 * 3, abs=EXACT)
    # Within 1 % of the paper's measured results.
    assert straight.linear_m == pytest.approx(0.45, rel=0.01)
    assert left.linear_m == pytest.approx(0.34, rel=0.01)
    assert math.degrees(left.angular_rad) == pytest.approx(20.4, rel=0.01)


def test_spinning_on_the_spot_turns_without_moving():
    cfg = RobotConfig.from_wheels(
        0.1,
        0.5,
        {Decision.STRAIGHT: (1.0, 1.0), Decision.LEFT: (-1.0, 1.0), Decision.RIGHT: (1.0, -1.0)},
    )
    left = cfg.moves[Decision.LEFT]
    assert left.linear_m == pytest.approx(0.0, abs=EXACT)
    assert left.angular_rad == pytest.approx(0.1 * 2 / 0.5 * 3.2, abs=EXACT)
    end = advance(Pose(1.0, 2.0, 0.0), left)
    assert (end.x, end.y) == pytest.approx((1.0, 2.0), abs=EXACT)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"moves": {Decision.STRAIGHT: Move(0.45, 0.0)}}, "moves"),
        ({"loops": 0}, "loops"),
        ({"bumper_radius_m": -0.1}, "bumper_radius_m"),
        ({"bumper": "triangle"}, "bumper"),
    ],
)
def test_robot_config_rejects_bad_values_naming_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        RobotConfig(**kwargs)


@pytest.mark.parametrize(("linear", "angular"), [(-0.1, 0.0), (math.nan, 0.0), (0.3, math.inf)])
def test_move_rejects_impossible_arcs(linear, angular):
    with pytest.raises(ValueError, match="Move"):
        Move(linear, angular)


def test_from_wheels_refuses_wheel_speeds_that_drive_backwards():
    # A move is a forward arc; reversing wheels must not silently become a forward move.
    speeds = {
        Decision.STRAIGHT: (-1.0, -1.0),
        Decision.LEFT: (0.5, 1.0),
        Decision.RIGHT: (1.0, 0.5),
    }
    with pytest.raises(ValueError, match="STRAIGHT"):
        RobotConfig.from_wheels(wheel_speeds_rad_s=speeds)
