"""Sensor and motion realism: off changes nothing, on is seeded, and each error is there."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from selfnav import Pose, Simulator, World
from selfnav.cli import main
from selfnav.sim import layouts
from selfnav.sim.nearest import grid_clearance
from selfnav.sim.realism import (
    PROFILES,
    CompassRealism,
    LidarRealism,
    MotionRealism,
    Realism,
    nearest_beams,
    urg_config,
)


@pytest.fixture(scope="module")
def world() -> World:
    return World.generate(seed=0)


def run(world: World, realism, seed: int = 3, n: int = 30):
    sim = Simulator(world, seed=seed, realism=realism)
    scans, bearings, poses = [], [], []
    for i in range(n):
        scans.append(sim.scan())
        bearings.append(sim.bearing_deg)
        r = sim.step(("STRAIGHT", "LEFT", "RIGHT")[i % 3])
        poses.append(r.pose.as_array())
        if r.collided or r.reached_goal:
            sim.reset()
    return np.array(scans), np.array(bearings), np.array(poses)


def test_realism_none_is_the_perfect_robot_draw_for_draw(world):
    for got, want in zip(run(world, "none"), run(world, None), strict=True):
        assert np.array_equal(got, want, equal_nan=True)
    sim = Simulator(world, seed=3)
    assert np.array_equal(sim.scan(), Simulator(world, seed=3, realism=Realism()).scan())


@pytest.mark.parametrize("profile", ["urg04lx", "harsh"])
def test_same_seed_same_noisy_scans_headings_and_slips(world, profile):
    a, b = run(world, profile), run(world, profile)
    for got, want in zip(a, b, strict=True):
        assert np.array_equal(got, want, equal_nan=True)
    other = run(world, profile, seed=4)
    assert not np.array_equal(a[0], other[0], equal_nan=True)


def test_lidar_noise_follows_the_datasheet(world):
    exact = Simulator(world, seed=0)
    noisy = Simulator(world, seed=0, realism=Realism("n", LidarRealism(noise=True)))
    truth = exact.scan_many(np.tile(exact.pose.as_array(), (400, 1)))
    got = noisy.scan_many(np.tile(exact.pose.as_array(), (400, 1)))
    both = np.isfinite(truth) & np.isfinite(got)
    err = got[both] - truth[both]
    r = truth[both]
    near, far = err[r <= 1.0], err[r > 1.5] / r[r > 1.5]
    if len(near) > 100:
        assert np.std(near) == pytest.approx(0.01, rel=0.15)
    assert np.std(far) == pytest.approx(0.01, rel=0.15)


def test_dropouts_and_spurious_returns_come_at_their_rates(world):
    cfg = LidarRealism(dropout_prob=0.1, spurious_prob=0.2)
    sim = Simulator(world, seed=0, realism=Realism("d", cfg))
    truth = Simulator(world, seed=0).scan_many(np.tile(sim.pose.as_array(), (300, 1)))
    got = sim.scan_many(np.tile(sim.pose.as_array(), (300, 1)))
    assert np.isnan(got).mean() == pytest.approx(0.1, abs=0.01)
    seen = ~np.isnan(got)
    shorter = (np.nan_to_num(got, posinf=99.0) < np.nan_to_num(truth, posinf=99.0) - 1e-12)[seen]
    assert shorter.mean() == pytest.approx(0.2, abs=0.02)


def test_the_urg_pattern_is_683_beams_resampled_by_nearest_angle(world):
    urg = urg_config(Simulator(world).lidar.config)
    assert urg.beams == 683 and urg.fov_deg == pytest.approx(239.77, abs=0.01)
    index = nearest_beams(urg, Simulator(world).lidar.config)
    assert index[0] == 0 and index[-1] == 682 and np.all(np.diff(index) >= 1)
    sim = Simulator(world, seed=0, realism=Realism("u", LidarRealism(urg_beams=True)))
    ranges = sim.scan()
    assert ranges.shape == (667,)
    exact = Simulator(world, seed=0).scan()
    # Nearest-beam resampling moves a beam by at most half a URG step (0.18 deg).
    both = np.isfinite(exact) & np.isfinite(ranges)
    assert np.median(np.abs(ranges[both] - exact[both])) < 0.02


def test_compass_bias_noise_and_disturbance_near_obstacles(world):
    pose = Pose(world.start_zones[0].x, world.start_zones[0].y, 0.3)
    biased = Simulator(world, seed=0, realism=Realism("b", compass=CompassRealism(bias_deg=5.0)))
    biased.reset(pose)
    true = Simulator(world, seed=0)
    true.reset(pose)
    assert (biased.bearing_deg - true.bearing_deg) % 360 == pytest.approx(5.0)
    cfg = CompassRealism(disturbance_deg=20.0, disturbance_decay_m=0.5)
    sim = Simulator(world, seed=0, realism=Realism("m", compass=cfg))
    rng = np.random.default_rng(1)
    near = []
    for _ in range(300):
        p = Pose(rng.uniform(0.5, 19.5), rng.uniform(0.5, 99.5), 0.0)
        if not sim.fits(p):
            continue
        sim.reset(p)
        e = (sim.bearing_deg - 90.0 + 180) % 360 - 180
        clearance = world.clearance(np.array([[p.x, p.y]]))[0]
        assert abs(e) <= 20.0 * math.exp(-clearance / 0.5) + 1e-9  # fades away from obstacles
        sim.reset(p)
        assert (sim.bearing_deg - 90.0 + 180) % 360 - 180 == pytest.approx(e)  # a fixed field
        if clearance < 0.5:
            near.append(abs(e))
    assert max(near) > 4.0


@pytest.mark.parametrize("kind", ["arena", "office", "forest"])
def test_grid_clearance_is_the_world_clearance_bit_for_bit(kind):
    # The compass disturbance's clearances come from the grid index: the same numbers.
    world = layouts.generate(kind, seed=2)
    rng = np.random.default_rng(1)
    points = rng.uniform((-5.0, -5.0), (world.width + 5.0, world.length + 5.0), (4000, 2))
    points = np.vstack([points, world.obstacles.polygons[:, 0] + 1e-3, [[1e3, -1e3]]])
    exact = world.clearance(points)
    assert np.array_equal(grid_clearance(world.obstacles, points), exact)
    assert (exact == 0).any() and (exact > 1.0).any()  # inside boxes and far from them


def test_wheel_slip_spreads_where_a_move_ends(empty_world):
    start = Pose(10.0, 10.0, math.pi / 2)
    cfg = Realism("s", motion=MotionRealism(arc_sigma_fraction=0.05, heading_sigma_deg=2.0))
    sim = Simulator(empty_world, seed=0, realism=cfg)
    lengths, yaws = [], []
    for _ in range(300):
        sim.reset(start)
        r = sim.step("STRAIGHT")
        lengths.append(r.path_length_m)
        yaws.append(r.pose.yaw)
    assert np.std(lengths) / 0.45 == pytest.approx(0.05, rel=0.2)
    assert np.degrees(np.std(yaws)) == pytest.approx(2.0, rel=0.2)


def test_bad_settings_and_names_are_refused():
    with pytest.raises(ValueError, match=r"LidarRealism\.dropout_prob"):
        LidarRealism(dropout_prob=1.5)
    with pytest.raises(ValueError, match=r"CompassRealism\.noise_std_deg"):
        CompassRealism(noise_std_deg=-1)
    with pytest.raises(ValueError, match=r"MotionRealism\.arc_sigma_fraction"):
        MotionRealism(arc_sigma_fraction=math.nan)
    with pytest.raises(ValueError, match="unknown realism profile"):
        Realism.profile("rainy")
    assert [Realism.profile(p).name for p in PROFILES] == list(PROFILES)


def test_evaluate_takes_a_realism_profile(tmp_path):
    out = tmp_path / "e"
    argv = ["evaluate", "greedy", "--decisions", "40", "--seeds", "1", "--quiet"]
    assert main([*argv, "--realism", "harsh", "--out", str(out)]) == 0
    report = json.loads((out / "metrics.json").read_text())
    assert report["realism"] == "harsh"
    assert main([*argv, "--out", str(tmp_path / "p")]) == 0
    assert "realism" not in json.loads((tmp_path / "p" / "metrics.json").read_text())


def test_the_gymnasium_env_takes_a_realism_profile():
    pytest.importorskip("gymnasium", reason="needs the gym extra")
    from selfnav.envs.arena import ArenaEnv

    a = ArenaEnv(realism="urg04lx", observation="ranges")
    b = ArenaEnv(realism="urg04lx", observation="ranges")
    oa, _ = a.reset(seed=5)
    ob, _ = b.reset(seed=5)
    assert np.array_equal(oa["ranges"], ob["ranges"])
    assert a.sim.realism.name == "urg04lx"
