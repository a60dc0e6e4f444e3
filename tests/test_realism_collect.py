"""Realism in collection, scan skew and its de-skewing, actuation latency."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest

from selfnav import Pose, Simulator, World
from selfnav.cli import main
from selfnav.collection import CollectConfig, collect
from selfnav.data import records
from selfnav.sim.actuation import CLEAR_MARGIN_M, actuated_move, move_arc
from selfnav.sim.compiled import Arena
from selfnav.sim.lidar import Lidar
from selfnav.sim.realism import LidarRealism, MotionRealism, Realism
from selfnav.sim.skew import deskew, skewed_scans


def _same(a: pa.Table, b: pa.Table) -> bool:
    """Tables equal, a dropout's NaN range equal to itself."""
    ranges = [np.array(t.column("ranges").to_pylist(), dtype=np.float64) for t in (a, b)]
    rest = [t.drop_columns(["ranges"]) for t in (a, b)]
    return rest[0].equals(rest[1]) and np.array_equal(*ranges, equal_nan=True)


def _job(tmp_path: Path, name: str, world, workers: int = 1, **kw) -> pa.Table:
    config = CollectConfig(good=kw.pop("good", 600), chunk_good=kw.pop("chunk_good", 200), **kw)
    collect(world, config, tmp_path / name, workers=workers)
    return records.read_records(tmp_path / name)


@pytest.mark.parametrize("mode", ["unsupervised", "expert"])
def test_realistic_collection_is_seeded_and_the_same_with_1_or_2_workers(
    tmp_path, default_world, mode
):
    good = 300 if mode == "unsupervised" else 60
    chunk = 100 if mode == "unsupervised" else 20
    kw = {"good": good, "chunk_good": chunk, "mode": mode}
    one = _job(tmp_path, "one", default_world, workers=1, realism="urg04lx", **kw)
    two = _job(tmp_path, "two", default_world, workers=2, realism="urg04lx", **kw)
    assert _same(one, two)
    perfect = _job(tmp_path, "perfect", default_world, **kw)
    other = _job(tmp_path, "other", default_world, realism="urg04lx", seed=1, **kw)
    ranges = one.column("ranges").to_pylist()
    assert ranges != perfect.column("ranges").to_pylist()
    assert ranges != other.column("ranges").to_pylist()
    assert any(math.isnan(r) for row in ranges for r in row if r is not None)  # dropouts
    manifest = json.loads((tmp_path / "one" / "_manifest.json").read_text())
    assert "urg04lx" in json.dumps(manifest)
    assert "realism" not in json.dumps(
        json.loads((tmp_path / "perfect" / "_manifest.json").read_text())
    )


def test_realistic_records_are_noisy_scans_of_slipped_walks(tmp_path, default_world):
    noisy = _job(tmp_path, "noisy", default_world, realism="harsh", good=300, chunk_good=300)
    sim = Simulator(default_world)
    poses = np.column_stack([noisy.column(c).to_numpy() for c in ("x", "y", "yaw")])
    exact = sim.scan_many(poses)
    got = np.array(noisy.column("ranges").to_pylist(), dtype=np.float64)
    both = np.isfinite(exact) & np.isfinite(got)
    error = np.abs(got[both] - exact[both])
    assert 0.005 < np.median(error) < 0.2  # noise, skew and resampling, not another place
    perfect = _job(tmp_path, "perfect", default_world, good=300, chunk_good=300)
    # Slip puts the walk elsewhere: the same seed's poses differ after the first moves.
    assert not np.allclose(noisy.column("x").to_numpy()[:50], perfect.column("x").to_numpy()[:50])


def test_collect_cli_takes_a_realism_profile_and_refuses_an_unknown_one(tmp_path, capsys):
    base = ["collect", "--good", "60", "--quiet", "--out"]
    assert main([*base, str(tmp_path / "r"), "--realism", "harsh"]) == 0
    assert json.loads(capsys.readouterr().out)["realism"] == "harsh"
    assert main([*base, str(tmp_path / "p")]) == 0
    assert "realism" not in json.loads(capsys.readouterr().out)
    with pytest.raises(SystemExit) as exit_:
        main([*base, str(tmp_path / "bad"), "--realism", "rainy"])
    assert exit_.value.code == 2
    assert "rainy" in capsys.readouterr().err
    assert not (tmp_path / "bad").exists()


# -- scan skew -------------------------------------------------------------------------
def _gaps(a: np.ndarray, b: np.ndarray, *more: np.ndarray) -> np.ndarray:
    """|a - b| over the beams where every scan given has a finite range."""
    seen = np.isfinite(a) & np.isfinite(b)
    for m in more:
        seen &= np.isfinite(m)
    return np.abs(a[seen] - b[seen])


def _facing_wall(make_world):
    """A box ahead and to the sides of a robot driving north in an open room."""
    world = make_world([(10.0, 13.0, 6.0, 0.4), (7.0, 11.0, 0.4, 4.0), (13.0, 11.0, 0.4, 4.0)])
    return world, np.array([[10.0, 10.0, math.pi / 2]])


def test_a_still_robot_scans_unskewed_and_a_moving_one_skewed(make_world):
    world, pose = _facing_wall(make_world)
    lidar = Lidar(world.obstacles)
    exact = lidar.scan_many(pose)
    still = skewed_scans(lidar, pose, np.zeros((1, 2)), 0.1, 3.2)
    assert np.array_equal(still, exact)
    fast = np.array([[0.45 * 20, 0.0]])  # 2.8 m/s: beam 0 leaves 0.28 m behind the end
    skewed = skewed_scans(lidar, pose, fast, 0.1, 3.2)
    assert skewed[0, -1] == pytest.approx(exact[0, -1], abs=0.01)  # the last beam: the end pose
    assert np.max(_gaps(skewed, exact)) > 0.1


@pytest.mark.parametrize("turn", [0.0, 0.6])
def test_deskewing_from_odometry_restores_the_end_pose_scan(make_world, turn):
    world, pose = _facing_wall(make_world)
    lidar = Lidar(world.obstacles)
    exact = lidar.scan_many(pose)[0]
    motion = np.array([[6.0, turn]])
    skewed = skewed_scans(lidar, pose, motion, 0.1, 3.2)[0]
    fixed = deskew(skewed.copy(), lidar.config, (6.0, turn), 0.1, 3.2)
    before = np.mean(_gaps(skewed, exact, fixed))
    after = np.mean(_gaps(fixed, exact, skewed))
    assert after < before / 3


def test_simulator_skews_along_its_last_move_and_deskew_is_an_option(make_world):
    world, _ = _facing_wall(make_world)
    skew = Realism("skew", LidarRealism(scan_time_ms=100.0))
    start = Pose(10.0, 8.0, math.pi / 2)
    plain, raw, fixed = (
        Simulator(world, seed=0),
        Simulator(world, seed=0, realism=skew),
        Simulator(world, seed=0, realism=skew, deskew=True),
    )
    scans = []
    for sim in (plain, raw, fixed):
        sim.reset(start)
        first = sim.scan()
        sim.step("STRAIGHT")
        scans.append(sim.scan())
        if sim is not plain:
            assert np.array_equal(first, plain.lidar.scan_many(start.as_array()[None])[0])
    exact, skewed, deskewed = scans
    assert not np.array_equal(exact, skewed)
    assert _gaps(deskewed, exact, skewed).sum() < _gaps(skewed, exact, deskewed).sum()


# -- actuation latency ----------------------------------------------------------------
def test_latency_carries_the_previous_command_into_the_next_move(empty_world):
    late = Realism("late", motion=MotionRealism(latency_ms=320.0))  # a tenth of a move
    start = Pose(10.0, 10.0, math.pi / 2)
    ideal, real = Simulator(empty_world, seed=0), Simulator(empty_world, seed=0, realism=late)
    for sim in (ideal, real):
        sim.reset(start)
    first_ideal, first_real = ideal.step("LEFT"), real.step("LEFT")
    # From standstill the wheels wait the latency: 90 % of the move's arc.
    assert first_real.path_length_m == pytest.approx(0.9 * first_ideal.path_length_m)
    second_ideal, second_real = ideal.step("RIGHT"), real.step("RIGHT")
    turned_ideal = second_ideal.pose.yaw - second_ideal.start.yaw
    turned_real = second_real.pose.yaw - second_real.start.yaw
    # A tenth of LEFT then nine tenths of RIGHT: the turn is 80 % of RIGHT's.
    assert turned_real == pytest.approx(0.8 * turned_ideal)
    with pytest.raises(ValueError, match=r"MotionRealism\.latency_ms"):
        MotionRealism(latency_ms=-1.0)


def test_a_latency_move_proven_clear_ends_where_sweeping_both_pieces_ends():
    # actuated_move skips sweeping the first piece (and the second's start clearance)
    # when the start's clearance proves them; every move must end as two sweeps end
    # (bit for bit inside the walkers: collections' records are unchanged).
    world = World.generate(seed=0)
    arena = Arena.build(world)
    a, o = arena, (arena.polygons, arena.centres, arena.radii)
    motion = MotionRealism(latency_ms=400.0).kernel_array(a.period_s)
    rng = np.random.default_rng(5)
    starts = rng.uniform((0.0, 0.0, -math.pi), (world.width, world.length, math.pi), (3000, 3))
    clear = world.clearance(starts[:, :2])
    starts = starts[clear > a.bumper[1]]
    skipped = swept = 0
    for x, y, yaw in starts:
        previous = a.moves[rng.integers(3)].copy()
        d = rng.integers(3)
        got = actuated_move(x, y, yaw, previous, *a.moves[d], motion, rng, a.bumper, *o)
        f = motion[2]
        hit, px, py, pyaw, _ = move_arc(x, y, yaw, *(previous * f), a.bumper, *o)
        want = (True, px, py, pyaw, *previous)
        if not hit:
            hit, px, py, pyaw, _ = move_arc(px, py, pyaw, *(a.moves[d] * (1 - f)), a.bumper, *o)
            want = (hit, px, py, pyaw, *a.moves[d])
        # The same contact; poses as compiled apart from Python's calls (to an ulp).
        assert got[0] == want[0]
        assert np.allclose(got[1:], want[1:], rtol=0.0, atol=1e-12)
        near = world.clearance(np.array([[x, y]]))[0] - previous[0] * f - a.bumper[1]
        skipped, swept = skipped + (near > CLEAR_MARGIN_M), swept + (near <= CLEAR_MARGIN_M)
    assert skipped > 100 and swept > 10  # both ways were driven


def test_evaluate_and_the_env_take_deskew(tmp_path):
    argv = ["evaluate", "greedy", "--decisions", "30", "--seeds", "1", "--quiet"]
    out = tmp_path / "e"
    assert main([*argv, "--realism", "urg04lx", "--deskew", "--out", str(out)]) == 0
    report = json.loads((out / "metrics.json").read_text())
    assert report["deskew"] is True and report["realism"] == "urg04lx"
    pytest.importorskip("gymnasium", reason="needs the gym extra")
    from selfnav.envs.arena import ArenaEnv

    env = ArenaEnv(realism="urg04lx", deskew=True, observation="ranges")
    env.reset(seed=1)
    assert env.sim.deskew
