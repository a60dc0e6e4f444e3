"""Frames and angle conventions: REP 103 yaw, compass bearings, heading offsets, sectors."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from selfnav import Pose, Sector, heading_offset_deg, sector_of, yaw_to_bearing_deg
from selfnav.frames import bearing_to_yaw, goal_direction, wrap_deg


@pytest.mark.parametrize(
    ("yaw", "bearing"),
    [(0.0, 90.0), (math.pi / 2, 0.0), (math.pi, 270.0), (-math.pi / 2, 180.0), (math.pi / 4, 45.0)],
)
def test_yaw_to_bearing_follows_rep_103_and_the_compass(yaw, bearing):
    # Yaw is CCW from east; bearings are CW from north: east is 90, north 0, west 270.
    assert float(yaw_to_bearing_deg(yaw)) == pytest.approx(bearing, abs=1e-12)
    assert Pose(0.0, 0.0, yaw).bearing_deg == pytest.approx(bearing, abs=1e-12)


def test_bearings_are_in_0_to_360():
    yaws = np.linspace(-10, 10, 1001)
    bearings = yaw_to_bearing_deg(yaws)
    assert bearings.min() >= 0.0 and bearings.max() < 360.0


@settings(max_examples=100, deadline=None)
@given(bearing=st.floats(0.0, 359.999))
def test_bearing_to_yaw_inverts_yaw_to_bearing(bearing):
    yaw = bearing_to_yaw(bearing)
    assert -math.pi < yaw <= math.pi
    back = float(yaw_to_bearing_deg(yaw))
    assert abs((back - bearing + 180.0) % 360.0 - 180.0) < 1e-9


@pytest.mark.parametrize("bearing", [0.0, 90.0, 200.0, 315.0])
def test_goal_direction_is_a_unit_vector_along_the_bearing(bearing):
    east, north = goal_direction(bearing)
    yaw = bearing_to_yaw(bearing)
    assert (east, north) == pytest.approx((math.cos(yaw), math.sin(yaw)), abs=1e-12)


@pytest.mark.parametrize(
    ("angle", "wrapped"),
    [(0.0, 0.0), (180.0, 180.0), (-180.0, 180.0), (190.0, -170.0), (540.0, 180.0), (-190.0, 170.0)],
)
def test_wrap_deg_lands_in_minus_180_exclusive_to_180_inclusive(angle, wrapped):
    assert float(wrap_deg(angle)) == pytest.approx(wrapped)


def test_heading_offset_is_positive_when_the_goal_is_on_the_left():
    # Facing bearing 30 (clockwise of north) the northern goal is on the robot's left.
    assert float(heading_offset_deg(30.0, 0.0)) == pytest.approx(30.0)
    assert float(heading_offset_deg(330.0, 0.0)) == pytest.approx(-30.0)
    assert float(heading_offset_deg(100.0, 90.0)) == pytest.approx(10.0)
    assert float(heading_offset_deg(10.0, 350.0)) == pytest.approx(20.0)
    np.testing.assert_allclose(heading_offset_deg([0.0, 180.0, 270.0], 90.0), [-90, 90, 180])


@pytest.mark.parametrize(
    ("bearing", "goal", "sector"),
    [
        (0.0, 0.0, Sector.N),
        (20.0, 0.0, Sector.N),
        (340.0, 0.0, Sector.N),
        (20.5, 0.0, Sector.E),
        (90.0, 0.0, Sector.E),
        (159.5, 0.0, Sector.E),
        (160.0, 0.0, Sector.S),
        (180.0, 0.0, Sector.S),
        (200.0, 0.0, Sector.S),
        (200.5, 0.0, Sector.W),
        (270.0, 0.0, Sector.W),
        (339.5, 0.0, Sector.W),
        # a goal that is not north
        (90.0, 90.0, Sector.N),
        (180.0, 90.0, Sector.E),
        (0.0, 90.0, Sector.W),
        (270.0, 90.0, Sector.S),
        (10.0, 350.0, Sector.N),
    ],
)
def test_sectors_of_the_heading_offset(bearing, goal, sector):
    assert sector_of(bearing, goal) is sector


def test_pose_holds_plain_floats_and_round_trips_arrays():
    pose = Pose(np.float32(1.5), 2, np.int64(0))
    assert all(type(v) is float for v in (pose.x, pose.y, pose.yaw))
    np.testing.assert_array_equal(pose.as_array(), [1.5, 2.0, 0.0])
    assert Pose.from_array([1.5, 2.0, 0.0]) == pose
    assert Pose.from_array(np.array([[1.0], [2.0], [3.0]])) == Pose(1.0, 2.0, 3.0)


def test_pose_is_immutable():
    pose = Pose(1.0, 2.0, 0.0)
    with pytest.raises(AttributeError):
        pose.x = 3.0  # type: ignore[misc]
