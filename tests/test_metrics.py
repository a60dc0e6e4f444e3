"""The SPEC section 9 figures on hand-made runs whose answers are known."""

from __future__ import annotations

import math

import numpy as np
import pytest

from selfnav.evaluation.metrics import mean_std, run_metrics, summarise
from selfnav.evaluation.rollout import Trajectory
from selfnav.frames import Pose, bearing_to_yaw, yaw_to_bearing_deg
from selfnav.sim.kinematics import Move, advance

STRAIGHT = Move(0.45, 0.0)
LEFT = Move(0.34, math.radians(20.4))
SOUTH_CENTRE = Pose(10.0, 2.0, bearing_to_yaw(0.0))


def _run(moves, start=SOUTH_CENTRE, collide_at=(), goal_at=()):
    """A trajectory driving ``moves`` exactly; decisions in ``collide_at`` end in a collision."""
    starts, ends, lengths = [], [], []
    pose = start
    for move in moves:
        end = advance(pose, move)
        starts.append(pose.as_array())
        ends.append(end.as_array())
        lengths.append(move.linear_m)
        pose = end
    n = len(moves)
    starts, ends = np.array(starts), np.array(ends)
    collided = np.isin(np.arange(n), collide_at)
    goal = np.isin(np.arange(n), goal_at)
    decisions = np.array([1 if m is STRAIGHT else 2 for m in moves], dtype=np.int8)
    return Trajectory(
        starts, ends, decisions, yaw_to_bearing_deg(starts[:, 2]), collided, goal, np.array(lengths)
    )


def test_straight_north_scores_full_marks():
    m = run_metrics(_run([STRAIGHT] * 50))
    assert m.direction == pytest.approx(1.0)
    assert m.north_time == 1.0
    assert m.collision_avoidance == 1.0
    assert (m.collisions, m.goal_arrivals, m.resets) == (0, 0, 0)
    assert m.path_length_m == pytest.approx(22.5)
    assert m.decisions_per_arrival is None


def test_straight_along_another_goal_bearing():
    east = Pose(2.0, 50.0, bearing_to_yaw(90.0))
    m = run_metrics(_run([STRAIGHT] * 10, start=east), goal_bearing_deg=90.0)
    assert m.direction == pytest.approx(1.0)
    assert m.north_time == 1.0
    # The same run judged against north goes nowhere along the goal.
    assert run_metrics(_run([STRAIGHT] * 10, start=east)).direction == pytest.approx(0.0, abs=1e-12)


def test_driving_away_from_the_goal_is_negative():
    south = Pose(10.0, 90.0, bearing_to_yaw(180.0))
    m = run_metrics(_run([STRAIGHT] * 10, start=south))
    assert m.direction == pytest.approx(-1.0)
    assert m.north_time == 0.0


def test_pure_avoidance_circling_goes_nowhere():
    # 300 turns of 20.4 deg are exactly 17 circles: the path closes, and the bearings
    # visit every multiple of 1.2 deg once, 33 of them within 20 deg of north.
    m = run_metrics(_run([LEFT] * 300))
    assert m.direction == pytest.approx(0.0, abs=1e-9)
    assert m.north_time == pytest.approx(33 / 300)
    assert m.collision_avoidance == 1.0


def test_one_collision_in_ten_decisions():
    m = run_metrics(_run([STRAIGHT] * 10, collide_at=[6]))
    assert m.collision_avoidance == pytest.approx(0.9)
    assert (m.collisions, m.resets) == (1, 1)


def test_reset_jumps_are_not_counted():
    run = _run([STRAIGHT] * 4, goal_at=[1])
    # Teleport the robot back south after the reset: starts of later decisions move.
    shifted = run.starts.copy()
    shifted[2:, 1] -= 80.0
    ends = run.ends.copy()
    ends[2:, 1] -= 80.0
    jumped = Trajectory(
        shifted,
        ends,
        run.decisions,
        run.bearings_deg,
        run.collided,
        run.reached_goal,
        run.path_length_m,
    )
    m = run_metrics(jumped)
    assert m.direction == pytest.approx(1.0)
    assert (m.goal_arrivals, m.resets, m.decisions_per_arrival) == (1, 1, 4.0)


def test_summary_means_and_sample_std():
    a = run_metrics(_run([STRAIGHT] * 10))
    b = run_metrics(_run([STRAIGHT] * 10, collide_at=[0, 1]))
    s = summarise([a, b])
    assert s["collision_avoidance"]["mean"] == pytest.approx(0.9)
    assert s["collision_avoidance"]["std"] == pytest.approx(np.std([1.0, 0.8], ddof=1))
    assert s["collisions"] == 2 and s["runs"] == 2
    assert mean_std([0.5]) == {"mean": 0.5, "std": 0.0}


def test_empty_run_is_an_error():
    empty = Trajectory(*(np.empty((0, 3)),) * 2, *(np.empty(0),) * 5)
    with pytest.raises(ValueError, match="no decisions"):
        run_metrics(empty)


def test_success_spl_and_collision_rates_count_finished_episodes():
    # Episodes: 0..2 arrives, 3..4 collides, 5..9 unfinished (not counted).
    run = _run([STRAIGHT] * 10, goal_at=[2], collide_at=[4])
    m = run_metrics(run, shortest=lambda x, y: 0.9)
    assert m.episodes == 2
    assert m.success_rate == pytest.approx(0.5)
    # The arrival drove 1.35 m where 0.9 m was the shortest; the collision scores 0.
    assert m.spl == pytest.approx(0.5 * 0.9 / 1.35)
    assert m.collisions_per_km == pytest.approx(1 / 4.5e-3)
    assert m.decisions_per_collision == 10
    # A planner longer than the drive caps the weight at 1; no planner, no SPL.
    assert run_metrics(run, shortest=lambda x, y: 5.0).spl == pytest.approx(0.5)
    assert run_metrics(run).spl is None


def test_success_is_none_without_a_finished_episode_and_skipped_in_means():
    open_run = run_metrics(_run([STRAIGHT] * 10))
    assert open_run.success_rate is None and open_run.decisions_per_collision is None
    done = run_metrics(_run([STRAIGHT] * 10, goal_at=[3]))
    s = summarise([open_run, done])
    assert s["success_rate"] == {"mean": 1.0, "std": 0.0}
    assert s["success_pooled"] == 1.0 and s["episodes"] == 1
