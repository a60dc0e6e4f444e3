"""The unsupervised collector keeps the paper's rules; jobs are deterministic and resumable."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest

from selfnav import Box, Decision, Pose, Simulator, StartZone, World
from selfnav.collection import CollectConfig, collect
from selfnav.collection.chunks import CollectionError, collect_chunk
from selfnav.collection.config import chunk_rng
from selfnav.collection.unsupervised import PaperRules, UnsupervisedWalker
from selfnav.data import records
from selfnav.sim.compiled import Arena, at_goal, fits, move, random_reset

H = 5


# -- worlds with known outcomes -------------------------------------------------------
def open_field() -> World:
    """20 x 20 m, nothing but walls; the start zone is tiny and central."""
    return World(20.0, 20.0, (), (StartZone(10.0, 10.0, 0.05),))


def pocket() -> World:
    """The start zone sits in a cell so tight that every move touches a box at once."""
    gap = 0.32  # bumper 0.30: it fits, but no move of 0.34 m or more can be made
    t = 0.2
    boxes = (
        Box(10.0, 10.0 + gap + t / 2, 2 * gap + 2 * t, t),
        Box(10.0, 10.0 - gap - t / 2, 2 * gap + 2 * t, t),
        Box(10.0 + gap + t / 2, 10.0, t, 2 * gap),
        Box(10.0 - gap - t / 2, 10.0, t, 2 * gap),
    )
    return World(20.0, 20.0, boxes, (StartZone(10.0, 10.0, 0.01),))


def short_corridor() -> World:
    """A closed corridor 1.5 m long and 0.7 m wide: a few moves fit, never six."""
    half, t, length = 0.35, 0.3, 1.5
    x0, y0 = 10.0, 10.0
    boxes = (
        Box(x0 - half - t / 2, y0, t, length + 2 * t),
        Box(x0 + half + t / 2, y0, t, length + 2 * t),
        Box(x0, y0 + length / 2 + t / 2, 2 * half, t),
        Box(x0, y0 - length / 2 - t / 2, 2 * half, t),
    )
    return World(20.0, 20.0, boxes, (StartZone(x0, y0, 0.02),))


def solid(arena: Arena) -> tuple:
    """The obstacle arrays the kernels take."""
    return arena.polygons, arena.centres, arena.radii


def walker(world: World, seed: int = 0, **rules) -> UnsupervisedWalker:
    return UnsupervisedWalker(Arena.build(world), np.random.default_rng(seed), PaperRules(**rules))


# -- a plain-Python reference, written from SPEC section 5 ----------------------------
def reference_walk(world: World, seed: int, decisions: int, horizon: int = H):
    """The rules as the SPEC words them, one Simulator.step_many at a time.

    It draws from its generator exactly as the compiled walker does (the reset
    kernel, then one uniform per choice), so both must agree record for record.
    """
    arena = Arena.build(world)
    sim = Simulator(world)
    rng = np.random.default_rng(seed)
    out = []
    episode = -1
    path: list[np.ndarray] = []
    tried: list[set[int]] = []
    taken: list[int] = []
    start = 0  # oldest unconfirmed point of this run
    for _ in range(decisions):
        if not path:
            _, x, y, yaw = random_reset(rng, arena.zones, arena.bumper, arena.bounds, *solid(arena))
            episode += 1
            path, tried, taken, start = [np.array([x, y, yaw])], [set()], [], 0
        n = len(path) - 1
        untried = [d for d in (1, 2, 3) if d not in tried[n]]
        d = untried[min(int(rng.random() * len(untried)), len(untried) - 1)]
        tried[n].add(d)
        del taken[n:]
        taken.append(d)
        ends, hit, _ = sim.step_many(path[n][None], [d])
        if hit[0]:
            p = max(n - horizon, start)  # the oldest unconfirmed point
            out.append((tuple(path[p]), taken[p], False, episode, p))
            del path[p + 1 :], tried[p + 1 :], taken[p + 1 :]
            if len(tried[p]) == 3:
                path = []  # dead end: reset
            continue
        path.append(ends[0])
        tried.append(set())
        if n - start >= horizon:  # decisions start .. start + horizon all executed
            out.append((tuple(path[start]), taken[start], True, episode, start))
            start += 1
        if sim.at_goal(Pose.from_array(ends[0])):
            path = []
    return out


@pytest.mark.parametrize("world_name", ["default", "corridor", "pocket"])
def test_compiled_walker_matches_the_reference_rules(default_world, world_name):
    world = {"default": default_world, "corridor": short_corridor(), "pocket": pocket()}[world_name]
    expected = reference_walk(world, seed=11, decisions=1500)
    got, _ = walker(world, seed=11).trace(1500)
    assert len(got) == len(expected)
    for i, (pose, d, good, episode, step) in enumerate(expected):
        assert tuple(got.poses[i]) == pose
        assert (got.decisions[i], got.good[i], got.episodes[i], got.steps[i]) == (
            d,
            good,
            episode,
            step,
        )


# -- the rules, one by one -------------------------------------------------------------
def test_reaching_point_k_plus_6_confirms_k_in_an_open_field():
    w = walker(open_field())
    early, log = w.trace(H)  # decisions 0..4: nothing confirmed yet
    assert len(early) == 0 and not log[:, 3].any()
    confirmed, _ = w.trace(1)  # decision 5 executed: point 6 reached, decision 0 is good
    assert confirmed.good.tolist() == [True] and confirmed.steps.tolist() == [0]
    more, _ = w.trace(7)  # reaching point 13 confirms decision 7
    assert more.steps.tolist() == list(range(1, 8)) and more.good.all()


def test_horizon_is_a_parameter():
    w = walker(open_field(), horizon=2)
    assert len(w.trace(2)[0]) == 0
    assert w.trace(1)[0].steps.tolist() == [0]


def test_collision_goes_back_to_n_minus_5_then_stays_at_the_unconfirmed_point(default_world):
    _, log = walker(default_world, seed=3).trace(6000)
    first_in_run: dict[int, int] = {}
    seen_first = seen_repeat = 0
    target: int | None = None
    episode = -1
    for row, (ep, point, _d, hit, _goal, back) in enumerate(log):
        if ep != episode:
            episode, target = ep, None
        if target is not None and point >= target + H + 1:
            target = None  # the point was confirmed since
        if not hit:
            continue
        if target is None:
            assert back == max(point - H, 0) or back > point - H - 1
            first_in_run.setdefault(ep, row)
            seen_first += 1
            target = back
        else:
            assert back == target, (row, point, back, target)
            seen_repeat += 1
        if row + 1 < len(log) and log[row + 1, 0] == ep:
            assert log[row + 1, 1] == back  # the next decision is taken at the rollback point
    assert seen_first > 50 and seen_repeat > 5


def test_first_collision_of_a_run_goes_back_exactly_h_points(default_world):
    _, log = walker(default_world, seed=5).trace(4000)
    checked = 0
    episode = -1
    for ep, point, _d, hit, _goal, back in log:
        if ep != episode:
            episode, collided = ep, False
        if hit and not collided:
            assert back == max(point - H, 0)
            collided = True
            checked += 1
    assert checked > 50


def test_options_at_a_point_are_distinct_and_exhaustion_is_a_dead_end(default_world):
    _, log = walker(default_world, seed=9).trace(6000)
    dead_ends = 0
    tried: dict[tuple[int, int], set[int]] = {}
    for row, (ep, point, d, hit, _goal, back) in enumerate(log):
        # A point reached afresh (after a move or a reset) has nothing tried; a point
        # the robot was sent back to remembers what failed there.
        if row == 0 or log[row - 1, 0] != ep or not log[row - 1, 3]:
            tried[(ep, point)] = set()
        assert d not in tried[(ep, point)]
        tried[(ep, point)].add(d)
        if hit and len(tried[(ep, back)]) == 3:
            dead_ends += 1
            if row + 1 < len(log):
                assert (log[row + 1, 0], log[row + 1, 1]) == (ep + 1, 0)  # reset
        elif hit and row + 1 < len(log):
            assert (log[row + 1, 0], log[row + 1, 1]) == (ep, back)
    assert dead_ends > 20


def test_dead_end_pocket_fails_all_three_options_then_resets():
    w = walker(pocket())
    recs, log = w.trace(90)
    assert log[:, 3].all()  # every move collides at once
    assert not recs.good.any() and len(recs) == 90
    assert (recs.steps == 0).all()
    for ep in range(30):
        assert sorted(recs.decisions[recs.episodes == ep].tolist()) == [1, 2, 3]
    assert w.counts["dead_ends"] == 30 and w.counts["episodes"] == 30


def test_short_corridor_never_confirms_and_always_goes_back_to_the_run_start():
    w = walker(short_corridor(), seed=2)
    recs, log = w.trace(3000)
    assert not recs.good.any()
    assert (recs.steps == 0).all()  # max(n - 5, start) is the start in a short run
    assert (log[log[:, 3] == 1, 5] == 0).all()
    assert w.counts["dead_ends"] >= w.counts["episodes"] - 1  # the last run may be unfinished


def near_goal() -> World:
    """An open field whose start zone lies 2 m short of the goal end (y >= 19 m)."""
    return World(20.0, 20.0, (), (StartZone(10.0, 17.0, 0.05),))


def test_reaching_the_goal_end_discards_the_unconfirmed_and_resets():
    recs, log = walker(near_goal(), seed=1).trace(3000)
    assert log[:, 4].sum() > 5
    confirmed = 0  # decisions confirmed so far in the run
    for row, (ep, point, _d, hit, goal, _back) in enumerate(log):
        if row and log[row - 1, 0] != ep:
            confirmed = 0
        if not hit and point + 1 - confirmed > H:
            confirmed += 1
        if goal:
            good = recs.good & (recs.episodes == ep)
            # Only what was confirmed by then is kept; the rest is gone with the reset.
            assert recs.steps[good].tolist() == list(range(confirmed))
            if row + 1 < len(log):
                assert (log[row + 1, 0], log[row + 1, 1]) == (ep + 1, 0)


def test_goal_rule_matches_the_reference():
    expected = reference_walk(near_goal(), seed=1, decisions=1500)
    got, log = walker(near_goal(), seed=1).trace(1500)
    assert log[:, 4].sum() > 3
    assert [(e[3], e[4], e[2]) for e in expected] == list(
        zip(got.episodes.tolist(), got.steps.tolist(), got.good.tolist(), strict=True)
    )


def test_no_reset_at_goal_when_the_rule_is_off():
    _, log = walker(near_goal(), seed=1, reset_at_goal=False).trace(2000)
    arrivals = np.flatnonzero(log[:, 4])
    assert any(r + 1 < len(log) and log[r + 1, 0] == log[r, 0] for r in arrivals)


def test_stopping_and_carrying_on_gives_the_same_walk(default_world):
    whole = walker(default_world, seed=4).run(900)
    w = walker(default_world, seed=4)
    parts = [w.run(100), w.run(500), w.run(300)]
    joined = np.concatenate([p.poses for p in parts])
    np.testing.assert_array_equal(joined, whole.poses)
    assert w.good == 900


# -- kernels agree with the simulator --------------------------------------------------
def test_kernels_move_fit_and_goal_exactly_as_the_simulator(default_world):
    sim = Simulator(default_world)
    arena = Arena.build(default_world)
    rng = np.random.default_rng(0)
    poses = np.column_stack(
        [rng.uniform(0.5, 19.5, 400), rng.uniform(0.5, 99.5, 400), rng.uniform(-3, 3, 400)]
    )
    for d in (1, 2, 3):
        ends, hit, _ = sim.step_many(poses, np.full(len(poses), d))
        for i, (x, y, yaw) in enumerate(poses):
            h, nx, ny, nyaw = move(x, y, yaw, d, arena.moves, arena.bumper, *solid(arena))
            assert h == hit[i] and (nx, ny, nyaw) == tuple(ends[i])
    for x, y, yaw in poses:
        pose = Pose(x, y, yaw)
        assert fits(x, y, yaw, arena.bumper, arena.bounds, *solid(arena)) == sim.fits(pose)
        assert at_goal(x, y, arena.goal) == sim.at_goal(pose)


def test_resets_land_in_start_zones_with_room(default_world):
    arena = Arena.build(default_world)
    rng = np.random.default_rng(1)
    yaws = []
    for _ in range(300):
        ok, x, y, yaw = random_reset(rng, arena.zones, arena.bumper, arena.bounds, *solid(arena))
        assert ok and default_world.is_free((x, y), 0.30)
        assert min(math.hypot(x - z.x, y - z.y) - z.r for z in default_world.start_zones) <= 1e-9
        yaws.append(yaw)
    assert -math.pi <= min(yaws) and max(yaws) < math.pi


# -- records of a chunk ------------------------------------------------------------------
@pytest.fixture(scope="module")
def chunk(default_world):
    config = CollectConfig(good=1500, chunk_good=1500, seed=2)
    table, stats = collect_chunk(default_world, config, 0)
    return config, table, stats


def test_every_good_record_resimulates_without_collision_and_its_scan_is_exact(
    default_world, chunk
):
    _, table, _ = chunk
    good = table.filter(pa.compute.equal(table.column("label"), "good"))
    assert good.num_rows == 1500
    poses = np.column_stack([good.column(c).to_numpy() for c in ("x", "y", "yaw")])
    decisions = np.array([Decision[d] for d in good.column("decision").to_pylist()])
    sim = Simulator(default_world)
    _, hit, _ = sim.step_many(poses, decisions)
    assert not hit.any()
    np.testing.assert_array_equal(
        records.ranges_array(good), sim.scan_many(poses).astype(np.float32)
    )


def test_chunk_records_carry_world_seed_source_and_sectors(default_world, chunk):
    from selfnav.frames import sector_of

    _, table, stats = chunk
    assert set(table.column("world_id").to_pylist()) == {default_world.world_id}
    assert set(table.column("source").to_pylist()) == {"unsupervised"}
    assert set(table.column("seed").to_pylist()) == {2}
    bearings = table.column("bearing_deg").to_numpy()
    sectors = table.column("sector").to_pylist()
    assert all(sector_of(b).value == s for b, s in zip(bearings, sectors, strict=True))
    assert stats["good"] == 1500 and stats["records"] == table.num_rows
    assert stats["bad"] == table.num_rows - 1500
    assert sum(stats["folders"].values()) == 1500


def test_chunk_seeds_are_spawned_children():
    a = chunk_rng(5, 3).random(4)
    b = np.random.default_rng(np.random.SeedSequence(5).spawn(4)[3]).random(4)
    np.testing.assert_array_equal(a, b)


# -- jobs: determinism, resume, bad input ---------------------------------------------
def _job(tmp_path: Path, name: str, world: World, workers: int = 1, **kw) -> pa.Table:
    config = CollectConfig(good=kw.pop("good", 1000), chunk_good=kw.pop("chunk_good", 300), **kw)
    collect(world, config, tmp_path / name, workers=workers)
    return records.read_records(tmp_path / name)


def test_records_do_not_depend_on_the_number_of_workers(tmp_path, default_world):
    one = _job(tmp_path, "one", default_world, workers=1)
    two = _job(tmp_path, "two", default_world, workers=2)
    assert one.equals(two)
    good = pa.compute.sum(pa.compute.equal(one.column("label"), "good")).as_py()
    assert good == 1000
    assert sorted(p.name for p in (tmp_path / "one").iterdir()) == [
        "_manifest.json",
        "part-000000.parquet",
        "part-000001.parquet",
        "part-000002.parquet",
        "part-000003.parquet",
    ]


def test_a_smaller_job_is_a_prefix_of_a_bigger_one(tmp_path, default_world):
    small = _job(tmp_path, "small", default_world, good=450)
    big = _job(tmp_path, "big", default_world, good=1000)
    assert small.equals(big.slice(0, small.num_rows))


def test_resume_after_an_interruption_gives_the_uninterrupted_records(tmp_path, default_world):
    config = CollectConfig(good=1000, chunk_good=200)
    whole = tmp_path / "whole"
    collect(default_world, config, whole)
    broken = tmp_path / "broken"
    seen = []

    def stop_after_two(stats):
        seen.append(stats["chunk"])
        if len(seen) == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        collect(default_world, config, broken, on_chunk=stop_after_two)
    assert len(records.list_shards(broken)) == 2
    (broken / ".part-000002.parquet.tmp-999").write_bytes(b"half a shard")
    summary = collect(default_world, config, broken, resume=True)
    assert summary.resumed == 2 and summary.good == 1000
    assert records.read_records(broken).equals(records.read_records(whole))
    assert not list(broken.glob(".*tmp*"))


def test_resume_after_kill_9_gives_the_uninterrupted_records(tmp_path, default_world):
    world_file = tmp_path / "world.json"
    default_world.save(world_file)
    out = tmp_path / "killed"
    # 80 chunks: far more than the two shards awaited before the kill, on any machine.
    args = ["--good", "40000", "--chunk-good", "500", "--world", str(world_file), "--quiet"]
    main = "import sys; from selfnav.cli import main; sys.exit(main(sys.argv[1:]))"
    cmd = [sys.executable, "-c", main, "collect", *args, "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and len(list(out.glob("part-*.parquet"))) < 2:
        assert proc.poll() is None, proc.stderr.read().decode()
        time.sleep(0.01)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    proc.stderr.close()
    written = len(list(out.glob("part-*.parquet")))
    assert 2 <= written < 80
    config = CollectConfig(good=40000, chunk_good=500)
    summary = collect(default_world, config, out, resume=True)
    assert summary.resumed >= 2
    collect(default_world, config, tmp_path / "whole")
    assert records.read_records(out).equals(records.read_records(tmp_path / "whole"))


def test_resume_refuses_another_world_or_job(tmp_path, default_world):
    out = tmp_path / "job"
    collect(default_world, CollectConfig(good=200, chunk_good=100), out)
    with pytest.raises(ValueError, match="world_id"):
        collect(open_field(), CollectConfig(good=200, chunk_good=100), out, resume=True)
    with pytest.raises(ValueError, match="seed"):
        collect(default_world, CollectConfig(good=200, chunk_good=100, seed=1), out, resume=True)
    with pytest.raises(ValueError, match="--resume"):
        collect(default_world, CollectConfig(good=200, chunk_good=100), out)


def test_resume_refuses_another_format(tmp_path, default_world):
    out = tmp_path / "job"
    collect(default_world, CollectConfig(good=100, chunk_good=100), out)
    text = (out / "_manifest.json").read_text().replace("selfnav-records/2", "selfnav-records/9")
    (out / "_manifest.json").write_text(text)
    with pytest.raises(records.RecordError, match="selfnav-records/9"):
        collect(default_world, CollectConfig(good=100, chunk_good=100), out, resume=True)


def test_a_damaged_shard_stops_resume_with_its_name(tmp_path, default_world):
    out = tmp_path / "job"
    collect(default_world, CollectConfig(good=200, chunk_good=100), out)
    shard = out / "part-000001.parquet"
    shard.write_bytes(shard.read_bytes()[:100])
    with pytest.raises(records.RecordError, match="part-000001"):
        collect(default_world, CollectConfig(good=200, chunk_good=100), out, resume=True)


def test_write_failure_is_clear_and_keeps_earlier_shards(tmp_path, default_world, monkeypatch):
    out = tmp_path / "job"
    real = records.pq.write_table
    calls = []

    def fail_second(*args, **kwargs):
        calls.append(1)
        if len(calls) == 2:
            raise OSError(28, "No space left on device")
        return real(*args, **kwargs)

    monkeypatch.setattr(records.pq, "write_table", fail_second)
    with pytest.raises(OSError, match=r"cannot write shard part-000001.*intact"):
        collect(default_world, CollectConfig(good=300, chunk_good=100), out)
    assert [p.name for p in records.list_shards(out)] == ["part-000000.parquet"]
    assert records.read_records(out).num_rows > 0


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"good": 0}, "good must be"),
        ({"good": -5}, "good must be"),
        ({"mode": "greedy"}, "unknown mode 'greedy'"),
        ({"chunk_good": 0}, "chunk_good"),
        ({"seed": -1}, "seed must be >= 0"),
        ({"horizon": -1}, "horizon"),
        ({"depth": 0}, "depth"),
    ],
)
def test_bad_job_settings_are_clear_errors(kwargs, message):
    with pytest.raises(ValueError, match=message):
        CollectConfig(**kwargs)


def test_unknown_backend_and_bad_workers(tmp_path, default_world):
    with pytest.raises(ValueError, match="unknown backend"):
        collect(default_world, CollectConfig(good=10), tmp_path / "a", backend="spark")
    with pytest.raises(ValueError, match="workers"):
        collect(default_world, CollectConfig(good=10), tmp_path / "b", workers=0)


def test_a_world_with_no_room_gives_up_clearly(tmp_path):
    config = CollectConfig(good=10, chunk_good=10, max_decisions_per_good=5)
    with pytest.raises(CollectionError, match="no room"):
        collect(pocket(), config, tmp_path / "job")


def test_ray_backend_writes_the_same_records_as_local_workers(tmp_path, default_world):
    # CI installs the ray extra, so this runs on a local Ray there.
    pytest.importorskip("ray", reason="the ray extra: pip install selfnav[ray]")
    config = CollectConfig(good=1000, chunk_good=300)
    collect(default_world, config, tmp_path / "ray", backend="ray", workers=2)
    collect(default_world, config, tmp_path / "local")
    assert records.read_records(tmp_path / "ray").equals(records.read_records(tmp_path / "local"))


def test_rectangle_bumper_records_resimulate_too(default_world):
    from selfnav import RobotConfig

    robot = RobotConfig(bumper="rectangle", bumper_length_m=0.5, bumper_width_m=0.45)
    table, _ = collect_chunk(default_world, CollectConfig(good=60, chunk_good=60), 0, robot)
    good = table.filter(pa.compute.equal(table.column("label"), "good"))
    poses = np.column_stack([good.column(c).to_numpy() for c in ("x", "y", "yaw")])
    decisions = np.array([Decision[d] for d in good.column("decision").to_pylist()])
    _, hit, _ = Simulator(default_world, robot=robot).step_many(poses, decisions)
    assert good.num_rows == 60 and not hit.any()
