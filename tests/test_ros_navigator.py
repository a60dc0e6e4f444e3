"""The robot-side loop: decide, drive one period, stop, rescan; stop on stale or bad input."""

import math

import numpy as np
import pytest
from rosmsgs import imu, laserscan

from selfnav import Decision, LidarConfig, RobotConfig
from selfnav.ros.navigator import STOP, Navigator, NavigatorConfig

MODEL = LidarConfig()
PERIOD = RobotConfig().decision_period_s


class Always:
    """A controller that always answers the same and remembers what it saw."""

    def __init__(self, decision):
        self.decision, self.seen = decision, []

    def decide(self, ranges, bearing_deg, goal_bearing_deg=0.0):
        self.seen.append((ranges.copy(), bearing_deg, goal_bearing_deg))
        return self.decision


def _open_scan():
    return laserscan(np.full(MODEL.beams, np.inf), MODEL.angle_min, MODEL.angle_increment)


def _fed(nav, t, yaw=math.pi / 2):
    nav.on_scan(_open_scan(), t)
    nav.on_imu(imu(yaw), t)


def test_a_decision_is_driven_for_one_period_then_the_robot_stops_and_waits_for_a_scan():
    nav = Navigator(Always(Decision.LEFT))
    _fed(nav, 0.0)
    cmd = nav.tick(0.0)
    v, w = RobotConfig().velocity(Decision.LEFT)
    assert (cmd.linear_x, cmd.angular_z) == pytest.approx((v, w))
    nav.on_scan(_open_scan(), 0.4)
    nav.on_imu(imu(1.6), 0.4)
    assert nav.tick(0.45) == cmd  # still driving
    _fed(nav, PERIOD - 0.1)
    assert nav.tick(PERIOD + 0.01) == STOP  # period over: stop
    assert nav.tick(PERIOD + 0.05) == STOP  # the freshest scan was taken while moving
    _fed(nav, PERIOD + 0.1)
    assert nav.tick(PERIOD + 0.15) == cmd  # a scan after the stop: the next decision
    assert len(nav.controller.seen) == 2


def test_stale_scan_or_heading_gives_a_zero_twist():
    lines = []
    nav = Navigator(Always(Decision.STRAIGHT), NavigatorConfig(max_age_s=0.5), log=lines.append)
    _fed(nav, 0.0)
    assert not nav.tick(0.1).is_stop
    assert nav.tick(0.7) == STOP  # no scan for 0.7 s while driving
    assert nav.state == "stale" and any("scan older" in line for line in lines)
    nav.on_scan(_open_scan(), 1.0)
    assert nav.tick(1.1) == STOP  # heading is 1.1 s old
    assert any("heading" in line for line in lines)


def test_goal_point_reached_gives_a_zero_twist_and_steers_for_it_before():
    controller = Always(Decision.STRAIGHT)
    nav = Navigator(controller, NavigatorConfig(goal_point=(10.0, 10.0), goal_tolerance_m=0.5))
    _fed(nav, 0.0)
    nav.on_position(10.0, 0.0, 0.0)
    assert not nav.tick(0.0).is_stop
    assert controller.seen[-1][2] == pytest.approx(0.0)  # the goal is due north
    nav.on_position(10.0, 9.7, 0.1)
    _fed(nav, 0.1)
    assert nav.tick(0.2) == STOP and nav.state == "arrived"


def test_a_bad_scan_is_refused_with_a_logged_reason_and_the_robot_stops():
    lines = []
    nav = Navigator(Always(Decision.STRAIGHT), log=lines.append)
    _fed(nav, 0.0)
    assert not nav.tick(0.0).is_stop
    bad = laserscan(np.ones(10), -1.0, 0.01, angle_max=1.0)  # fields disagree
    assert not nav.on_scan(bad, 0.1)
    assert nav.tick(0.1) == STOP
    assert any("refused scan" in line and "angles disagree" in line for line in lines)
    empty = laserscan([], -1.0, 0.01, angle_max=-1.0)
    assert not nav.on_scan(empty, 0.2)
    assert nav.tick(0.2) == STOP
    assert any("no ranges" in line for line in lines)


def test_a_bad_heading_stops_the_robot_and_good_data_brings_it_back():
    lines = []
    nav = Navigator(Always(Decision.STRAIGHT), log=lines.append)
    _fed(nav, 0.0)
    assert not nav.tick(0.0).is_stop
    skewed = imu(math.pi / 2)
    skewed.orientation.z *= 1.5  # not a unit quaternion any more
    for t in (0.1, 0.2, 0.3):
        assert not nav.on_imu(skewed, t)
        assert nav.tick(t) == STOP
    assert sum("not a unit quaternion" in line for line in lines) == 1  # logged once
    _fed(nav, 0.4)
    assert not nav.tick(0.4).is_stop  # recovered: a fresh scan and heading, a new decision
    assert any("heading usable again" in line for line in lines)


def test_an_all_nan_scan_is_refused_rather_than_read_as_free_space():
    lines = []
    nav = Navigator(Always(Decision.STRAIGHT), log=lines.append)
    nav.on_imu(imu(math.pi / 2), 0.0)
    assert not nav.on_scan(
        laserscan(np.full(MODEL.beams, np.nan), MODEL.angle_min, MODEL.angle_increment), 0.0
    )
    assert nav.tick(0.0) == STOP
    assert any("no valid range" in line for line in lines)


def test_a_move_ends_on_a_whole_nanosecond_clock():
    nav = Navigator(Always(Decision.STRAIGHT))
    t0_ns = 8_200_000_000  # 8.2 s + 3.2 s > 11.4 s in floating point
    _fed(nav, t0_ns * 1e-9)
    assert not nav.tick(t0_ns * 1e-9).is_stop
    end = (t0_ns + 3_200_000_000) * 1e-9
    _fed(nav, end - 0.1)  # fresh inputs: only the move's end can stop it
    assert nav.tick(end) == STOP
