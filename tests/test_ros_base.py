"""The simulated base: whatever velocities arrive, integrated exactly, stopped by the bumper."""

import math

import pytest

from selfnav import Decision, Pose, RobotConfig, Simulator
from selfnav.ros.base import VelocityBase

PERIOD = RobotConfig().decision_period_s


def _pair(world, pose=None):
    sim, ref = Simulator(world, seed=0), Simulator(world, seed=0)
    if pose is not None:
        sim.reset(pose)
        ref.reset(pose)
    return VelocityBase(sim, cmd_timeout_s=0.5), ref


def _hold(base, linear, angular, start, duration, every=0.1):
    """Repeat a command every ``every`` s for ``duration`` s, as a controller does."""
    t = start
    while t < start + duration - 1e-12:
        base.command(linear, angular, t)
        t += every
    base.command(0.0, 0.0, start + duration)
    return start + duration


def test_a_decisions_twist_held_for_its_period_ends_where_simulator_step_does(default_world):
    base, ref = _pair(default_world)
    robot, t = RobotConfig(), 0.0
    for decision in (Decision.LEFT, Decision.STRAIGHT, Decision.RIGHT, Decision.LEFT):
        t = _hold(base, *robot.velocity(decision), t, PERIOD)
        ref.step(decision)
        t += 1.0
        got = base.advance(t).pose  # standing still afterwards
        assert (got.x, got.y) == pytest.approx((ref.pose.x, ref.pose.y), abs=1e-9)
        assert got.yaw == pytest.approx(ref.pose.yaw, abs=1e-9)
    assert base.state.contacts == 0


def test_any_velocity_is_an_exact_arc_forwards_or_backwards(empty_world):
    start = Pose(10.0, 10.0, 0.3)
    base, _ = _pair(empty_world, start)
    v, w, dt = -0.4, 0.25, 2.0  # reversing while turning left
    _hold(base, v, w, 0.0, dt, every=0.05)
    got = base.state.pose
    radius, turn = v / w, w * dt
    x = start.x + radius * (math.sin(start.yaw + turn) - math.sin(start.yaw))
    y = start.y - radius * (math.cos(start.yaw + turn) - math.cos(start.yaw))
    assert (got.x, got.y, got.yaw) == pytest.approx((x, y, start.yaw + turn), abs=1e-9)
    assert base.state.distance_m == pytest.approx(abs(v) * dt)


def test_a_command_older_than_the_timeout_stops_the_robot(empty_world):
    base, _ = _pair(empty_world, Pose(10.0, 10.0, math.pi / 2))
    base.command(0.5, 0.0, 0.0)
    assert base.advance(0.2).linear == 0.5
    state = base.advance(5.0)  # nothing new since t=0: it stopped at t=0.5
    assert state.linear == 0.0 and state.pose.y == pytest.approx(10.25)


def test_the_bumper_stops_the_robot_where_simulator_step_stops(make_world):
    world = make_world([(10.0, 12.0, 2.0, 1.0)])
    start = Pose(10.0, 10.0, math.pi / 2)  # 1.5 m south of the box, facing it
    base, ref = _pair(world, start)
    _hold(base, 0.5, 0.0, 0.0, 4.0)
    ref.reset(start)
    while not ref.step(Decision.STRAIGHT).collided:
        pass
    state = base.state
    assert state.in_contact and state.contacts == 1
    assert state.pose.y == pytest.approx(ref.pose.y, abs=1e-9) == pytest.approx(11.2)
    _hold(base, 0.5, 0.2, 4.0, 1.0)  # pushing on: the bumper holds it where it is
    assert base.state.in_contact and base.state.pose.y == pytest.approx(11.2)
    _hold(base, -0.5, 0.0, 5.0, 1.0)  # backing off releases the bumper
    assert not base.state.in_contact and base.state.pose.y == pytest.approx(10.7)
    assert base.state.contacts == 1


def test_a_non_finite_command_is_refused(empty_world):
    base, _ = _pair(empty_world)
    with pytest.raises(ValueError, match="not finite"):
        base.command(math.nan, 0.0, 0.0)


def test_a_command_sent_before_now_is_replayed_from_when_it_was_sent(empty_world):
    base, _ = _pair(empty_world, Pose(10.0, 10.0, math.pi / 2))
    base.cmd_timeout_s = 5.0
    base.command(0.5, 0.0, 0.0)
    base.advance(1.0)  # the simulation ran on while a stop sent at 0.8 s waited
    base.command(0.0, 0.0, 0.8)
    assert base.state.time_s == 1.0 and base.state.pose.y == pytest.approx(10.4)
    base.command(0.5, 0.0, 0.5)  # sent before the previous command: from that one on
    assert base.advance(1.2).pose.y == pytest.approx(10.6)
