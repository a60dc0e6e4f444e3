"""Moving obstacles: where the lidar sees them, the swept check that catches them
mid-move (and its bound), bounces, seeding, and their use in evaluation and the env."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest

from selfnav import Box, StartZone, World
from selfnav.cli import main
from selfnav.envs.arena import ArenaEnv
from selfnav.evaluation.protocol import evaluate
from selfnav.frames import Pose
from selfnav.sim.kinematics import advance
from selfnav.sim.movers import LOOP_S, MOVER_STEP_M, scatter
from selfnav.sim.shapes import Mover, WorldError
from selfnav.sim.simulator import Simulator

_ZONES = (StartZone(1.0, 1.0, 0.5),)


def _world(*movers: Mover, boxes: tuple[Box, ...] = ()) -> World:
    return World(10.0, 20.0, boxes, _ZONES, movers=movers)


def _person(x: float, y: float, vx: float = 0.0, vy: float = 0.0) -> Mover:
    return Mover("disc", x, y, vx, vy, r=0.25)


def test_a_world_with_movers_round_trips_as_format_2():
    world = _world(_person(5.0, 12.0, 0.5, 0.0), Mover("box", 3.0, 8.0, 0.0, -0.4, w=0.6, h=0.4))
    text = world.to_json()
    assert json.loads(text)["format"] == "selfnav-world/2"
    assert json.loads(text)["movers"][1] == {
        "shape": "box", "x": 3.0, "y": 8.0, "w": 0.6, "h": 0.4, "vx": 0.0, "vy": -0.4
    }  # fmt: skip
    assert World.from_json(text) == world
    assert json.loads(_world().to_json())["format"] == "selfnav-world/1"


@pytest.mark.parametrize(
    ("mover", "message"),
    [
        (_person(5.0, 10.0), "movers[0]: mover at (5.0, 10.0) overlaps a box or wall"),
        (_person(1.2, 1.2), "movers[0]: mover at (1.2, 1.2) overlaps start_zones[0]"),
        (Mover("disc", 5.0, 15.0, 0.0, 0.0, r=0.0), "movers[0].r: size must be > 0"),
        (Mover("cart", 5.0, 15.0, 0.0, 0.0, r=0.3), "movers[0].shape: expected one of"),
        (_person(9.9, 15.0), "reaches outside the arena"),
    ],
)
def test_bad_movers_are_refused_naming_the_field(mover, message):
    with pytest.raises(WorldError, match=re.escape(message)):
        _world(mover, boxes=(Box(5.0, 10.0, 1.0, 1.0),))


def test_the_lidar_sees_a_mover_where_it_is_at_scan_time():
    # A person 2 m ahead walking east at 1 m/s: ahead now, gone after one move.
    sim = Simulator(_world(_person(5.0, 12.0, 1.0, 0.0)))
    sim.reset(Pose(5.0, 10.0, math.pi / 2))
    ahead = sim.lidar.config.beams // 2
    assert sim.scan()[ahead] == pytest.approx(2.0 - 0.25)
    sim.step("LEFT")
    sim.reset(Pose(5.0, 10.0, math.pi / 2))
    assert math.isinf(sim.scan()[ahead])
    # The batch form sees it frozen where it is now (5 + 3.2 m east).
    rows = sim.scan_many([[5.0 + 3.2, 10.0, math.pi / 2]])
    assert rows[0, ahead] == pytest.approx(1.75)


def test_a_mover_crossing_the_path_mid_move_is_caught():
    # The robot drives north from (5, 10); a person walks west through its path. At the
    # start and at the end of the move the two are metres apart; mid-move they meet.
    person = _person(7.0, 10.225, -1.4, 0.0)
    sim = Simulator(_world(person))
    start = Pose(5.0, 10.0, math.pi / 2)
    sim.reset(start)
    end_if_free = advance(start, sim.robot.moves[1])
    period = sim.robot.decision_period_s
    assert math.hypot(end_if_free.x - (7.0 - 1.4 * period), end_if_free.y - 10.225) > 2.0
    result = sim.step("STRAIGHT")
    assert result.collided and 0.0 < result.path_length_m < 0.45
    # Without the mover the same move is free.
    assert not Simulator(_world()).step_many([start.as_array()], np.array([1]))[1][0]


def _true_min_gap(start: Pose, move, mover: Mover, period: float) -> float:
    """Brute force: the smallest centre gap over 20,000 instants (no bounce in reach)."""
    f = np.linspace(0.0, 1.0, 20001)
    poses = [advance(start, move, float(v)) for v in f[::10]]
    xs = np.interp(f, f[::10], [p.x for p in poses])
    ys = np.interp(f, f[::10], [p.y for p in poses])
    mx, my = mover.x + mover.vx * period * f, mover.y + mover.vy * period * f
    return float((np.hypot(xs - mx, ys - my) - 0.25 - 0.30).min())


def test_the_swept_check_never_misses_and_stops_early_by_at_most_its_bound():
    rng = np.random.default_rng(7)
    caught = free = 0
    for _ in range(60):
        angle = rng.uniform(-math.pi, math.pi)
        speed = rng.uniform(0.2, 0.8)  # no bounce within a move
        x, y = 5.0 + rng.uniform(-1.2, 1.2), 10.4 + rng.uniform(-0.4, 1.0)
        mover = _person(x, y, speed * math.cos(angle), speed * math.sin(angle))
        start = Pose(5.0, 9.4, math.pi / 2 + rng.uniform(-0.5, 0.5))
        try:
            sim = Simulator(_world(mover))
        except WorldError:
            continue
        if math.hypot(mover.x - start.x, mover.y - start.y) < 0.6:
            continue
        sim.reset(start)
        decision = int(rng.integers(1, 4))
        result = sim.step(decision)
        move, period = sim.robot.moves[decision], sim.robot.decision_period_s
        true_gap = _true_min_gap(start, move, mover, period)
        if true_gap < 0.0:
            assert result.collided  # never missed
        if result.collided:
            caught += 1
            assert true_gap <= MOVER_STEP_M / 2 + 1e-3
        else:
            free += 1
    assert caught >= 8 and free >= 8


def test_movers_bounce_off_walls_and_boxes_and_stay_inside():
    world = _world(_person(5.0, 15.0, 2.0, 0.0), boxes=(Box(5.0, 5.0, 10.0, 0.2),))
    sim = Simulator(world)
    xs = []
    for _ in range(20):
        sim.step("LEFT")
        xs.append(float(sim.movers.table[0, 1]))
    assert min(xs) >= 0.25 and max(xs) <= 10.0 - 0.25
    assert sim.movers.table[0, 5] in (2.0, -2.0)  # speed kept, direction flipped by bounces
    assert np.diff(xs).min() < 0 < np.diff(xs).max()  # it came back
    assert sim.movers.time_s == pytest.approx(20 * 100 * LOOP_S)


def test_scattered_movers_are_seeded_and_clear_of_everything():
    base = World.generate(seed=0)
    a, b = scatter(base, 6, seed=3, shape="mixed"), scatter(base, 6, seed=3, shape="mixed")
    assert a == b and a != scatter(base, 6, seed=4, shape="mixed")
    assert [m.shape for m in a.movers] == ["disc", "box"] * 3
    assert all(math.hypot(m.vx, m.vy) == pytest.approx(0.8, abs=1e-3) for m in a.movers)
    with pytest.raises(ValueError, match="movers: shape must be"):
        scatter(base, 1, shape="cart")


def test_evaluation_with_movers_is_reproducible_across_workers():
    one = evaluate("vfh", seeds=2, decisions=60, workers=1, movers=4).report()
    two = evaluate("vfh", seeds=2, decisions=60, workers=2, movers=4).report()
    strip = lambda r: [{k: v for k, v in s.items() if k != "seconds"} for s in r["per_seed"]]  # noqa: E731
    assert strip(one) == strip(two) and one["movers"] == 4
    static = evaluate("vfh", seeds=1, decisions=60).report()
    assert "movers" not in static


def test_world_and_evaluate_commands_take_movers(tmp_path):
    path = tmp_path / "w.json"
    args = ["world", "--kind", "office", "--movers", "3", "--mover-shape", "box"]
    assert main([*args, "--out", str(path)]) == 0
    movers = json.loads(path.read_text())["movers"]
    assert len(movers) == 3 and {m["shape"] for m in movers} == {"box"}
    out = tmp_path / "eval"
    args = ["evaluate", "greedy", "--world", str(path), "--movers", "2", "--decisions", "40"]
    assert main([*args, "--seeds", "1", "--out", str(out), "--quiet", "--workers", "1"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["movers"] == 2 and metrics["decisions"] == 40


def test_the_env_restarts_movers_on_reset_so_episodes_repeat():
    env = ArenaEnv(movers=5, observation="ranges")

    def episode():
        env.reset(seed=11)
        return [env.step(0)[0]["ranges"].copy() for _ in range(5)]

    first, second = episode(), episode()
    assert all(np.array_equal(a, b) for a, b in zip(first, second, strict=True))
    assert env.sim.movers is not None and len(env.world.movers) == 5


def test_under_harsh_realism_a_mover_is_seen_in_skewed_scans_and_caught_under_latency():
    # harsh: URG-04LX beams, a 100 ms skewed scan, slip and 200 ms actuation latency.
    sim = Simulator(_world(_person(5.0, 14.45)), realism="harsh", seed=3)
    sim.reset(Pose(5.0, 10.0, math.pi / 2))
    sim.step("STRAIGHT")  # now driving: the next scan is skewed along the move
    p = sim.pose
    towards = math.atan2(14.45 - p.y, 5.0 - p.x) - p.yaw
    beam = int(np.argmin(np.abs(sim.lidar.config.angles() - towards)))
    seen = sim.scan()[beam - 4 : beam + 5]
    nearest = math.hypot(p.x - 5.0, p.y - 14.45) - 0.25
    assert np.any(np.abs(seen - nearest) < 0.1), (seen, nearest)
    # A person standing 0.6 m ahead: the late, slipped move still ends at it.
    sim = Simulator(_world(_person(5.0, 10.6)), realism="harsh", seed=3)
    sim.reset(Pose(5.0, 10.0, math.pi / 2))
    result = sim.step("STRAIGHT")
    assert result.collided and result.path_length_m < 0.1


def test_the_expert_plans_around_movers_where_they_are():
    # A person standing in the robot's way: the expert goes round, never into them.
    world = World(6.0, 20.0, (), (StartZone(3.0, 8.0, 0.5),), movers=(_person(3.0, 10.0),))
    report = evaluate("expert", world, seeds=1, decisions=30, start="initial").report()
    assert report["collisions"] == 0 and report["direction"]["mean"] > 0.5
