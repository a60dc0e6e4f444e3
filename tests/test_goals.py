"""Goal points: steer for the bearing to a point, stop within its tolerance, and judge
success and SPL there; worlds without one behave as before."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from selfnav import Box, StartZone, World
from selfnav.cli import main
from selfnav.envs.arena import ArenaEnv
from selfnav.evaluation.protocol import evaluate
from selfnav.evaluation.rollout import Trajectory
from selfnav.frames import Pose
from selfnav.sim.goals import ARRIVAL_STEP_M
from selfnav.sim.shapes import Goal, WorldError
from selfnav.sim.simulator import Simulator

_GOAL = Goal(5.0, 15.0, 0.5)


def _corridor(goal: Goal | None = _GOAL) -> World:
    return World(10.0, 20.0, (), (StartZone(5.0, 2.0, 0.5),), goal=goal)


def test_the_robot_stops_within_the_tolerance_of_the_goal_point():
    sim = Simulator(_corridor())
    sim.reset(Pose(5.0, 10.0, math.pi / 2))
    for _ in range(20):
        result = sim.step("STRAIGHT")
        if result.reached_goal:
            break
    assert result.reached_goal and not result.collided
    gap = math.hypot(result.pose.x - 5.0, result.pose.y - 15.0)
    # Stopped on entering the disc, not at the end of the 0.45 m move.
    assert 0.5 - ARRIVAL_STEP_M - 1e-9 <= gap <= 0.5
    assert result.path_length_m < 0.45


def test_the_bearing_to_steer_for_is_the_bearing_to_the_point():
    sim = Simulator(_corridor(Goal(9.0, 2.0, 0.5)))
    sim.reset(Pose(5.0, 2.0, 0.0))
    assert sim.target_bearing_deg() == pytest.approx(90.0)  # due east
    assert Simulator(_corridor(None), goal_bearing_deg=30.0).target_bearing_deg() == 30.0
    # An explicit goal replaces the world's.
    sim = Simulator(_corridor(None), goal=Goal(1.0, 2.0, 0.3))
    assert sim.target_bearing_deg() == pytest.approx(270.0)


def test_a_goal_passed_on_the_far_side_of_a_wall_is_not_reached():
    wall = Box(5.0, 12.0, 10.0, 0.2)
    world = World(10.0, 20.0, (wall,), (StartZone(5.0, 2.0, 0.5),), goal=Goal(5.0, 12.5, 0.5))
    sim = Simulator(world)
    sim.reset(Pose(5.0, 10.5, math.pi / 2))
    result = sim.step("STRAIGHT")
    for _ in range(5):
        if result.collided:
            break
        result = sim.step("STRAIGHT")
    assert result.collided and not result.reached_goal


def test_evaluate_counts_success_and_spl_at_the_point(tmp_path, capsys):
    world = tmp_path / "w.json"
    _corridor(None).save(world)
    out = tmp_path / "eval"
    args = ["evaluate", "greedy", "--world", str(world), "--goal", "5,12,0.5"]
    args += ["--decisions", "60", "--seeds", "1", "--start", "initial", "--out", str(out)]
    assert main([*args, "--quiet", "--workers", "1"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["goal"] == {"x": 5.0, "y": 12.0, "r": 0.5}
    assert metrics["goal_arrivals"] >= 2 and metrics["collisions"] == 0
    assert metrics["success_rate"]["mean"] == 1.0
    # Straight at the point from 10 m: SPL near 1 (the planner's grid is within a few %).
    assert metrics["spl"]["mean"] > 0.9
    assert metrics["direction"]["mean"] > 0.9
    assert "goal point (5, 12) within 0.5 m" in capsys.readouterr().out


def test_evaluate_refuses_a_goal_inside_a_box(tmp_path, capsys):
    world = tmp_path / "w.json"
    World(10.0, 20.0, (Box(5.0, 10.0, 2.0, 2.0),), (StartZone(5.0, 2.0, 0.5),)).save(world)
    out = tmp_path / "eval"
    args = ["evaluate", "greedy", "--world", str(world), "--goal", "5,10", "--out", str(out)]
    assert main(args) == 2
    assert "goal: (5.0, 10.0) lies inside boxes[0]" in capsys.readouterr().err
    assert not out.exists()


def test_world_check_verifies_the_goal_point(tmp_path, capsys):
    path = tmp_path / "forest.json"
    assert main(["world", "--kind", "forest", "--goal", "10,60", "--out", str(path)]) == 0
    assert json.loads(path.read_text())["goal"] == {"x": 10.0, "y": 60.0, "r": 0.5}
    assert main(["world", "--check", str(path)]) == 0
    assert "the goal point (10, 60) is reachable" in capsys.readouterr().out
    # Walled off: a box ring around the point.
    ring = [Box(6.0, 9.0, 4.4, 0.2), Box(6.0, 13.0, 4.4, 0.2)]
    ring += [Box(4.0, 11.0, 0.2, 4.0), Box(8.0, 11.0, 0.2, 4.0)]
    walled = _corridor(Goal(6.0, 11.0, 0.5))
    dataclasses.replace(walled, boxes=tuple(ring)).save(path)
    assert main(["world", "--check", str(path)]) == 2
    assert "no way through free space from the start zones to the goal point" in (
        capsys.readouterr().err
    )
    # No room for the bumper anywhere within the tolerance.
    tight = [Box(5.0, 14.65, 10.0, 0.2), Box(5.0, 15.35, 10.0, 0.2)]
    dataclasses.replace(_corridor(Goal(5.0, 15.0, 0.2)), boxes=tuple(tight)).save(path)
    assert main(["world", "--check", str(path)]) == 2
    assert "no room for the robot's bumper within 0.2 m of the goal point" in (
        capsys.readouterr().err
    )


def test_goal_worlds_reject_bad_points():
    with pytest.raises(WorldError, match=r"goal: .* outside the arena"):
        _corridor(Goal(50.0, 1.0, 0.5))
    with pytest.raises(WorldError, match=r"goal.r: tolerance must be > 0"):
        _corridor(Goal(5.0, 5.0, 0.0))


def test_runs_with_and_without_a_goal_point_round_trip(tmp_path):
    ev = evaluate("greedy", _corridor(), seeds=1, decisions=30, start="initial")
    traj = ev.runs[0].trajectory
    assert traj.goal_point.tolist() == [5.0, 15.0, 0.5]
    loaded = Trajectory.load(traj.save(tmp_path / "goal.npz"))
    assert loaded.goal_point.tolist() == [5.0, 15.0, 0.5]
    plain = evaluate("greedy", _corridor(None), seeds=1, decisions=30).runs[0].trajectory
    with np.load(plain.save(tmp_path / "plain.npz")) as data:
        assert "goal_point" not in data  # written exactly as before goal points
    assert Trajectory.load(tmp_path / "plain.npz").goal_point.size == 0


def test_the_expert_reaches_a_goal_point_in_the_paper_arena(default_world):
    world = dataclasses.replace(default_world, goal=Goal(10.0, 20.0, 0.5))
    report = evaluate("expert", world, seeds=1, decisions=200, start="initial").report()
    assert report["goal_arrivals"] >= 2 and report["collisions"] == 0
    assert report["spl"]["mean"] > 0.8


def test_the_env_rewards_progress_towards_the_point_and_ends_there():
    env = ArenaEnv(_corridor(), observation="ranges")
    env.reset(seed=0, options={"pose": (5.0, 13.0, math.pi / 2)})
    _, reward, terminated, _, info = env.step(0)
    assert reward == pytest.approx(0.45, abs=1e-6)
    for _ in range(5):
        if terminated:
            break
        _, reward, terminated, _, info = env.step(0)
    assert terminated and info["reached_goal"] and reward > env.goal_bonus
