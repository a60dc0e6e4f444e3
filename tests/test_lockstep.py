"""Runs driven in lockstep (one batched decision per step) are the runs driven one by one."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from selfnav import Simulator, World, load_controller
from selfnav.cli import main
from selfnav.evaluation.lockstep import drive_together
from selfnav.evaluation.metrics import run_metrics
from selfnav.evaluation.protocol import UNSEEN_WORLD_SEED, evaluate, shortest_paths
from selfnav.evaluation.rollout import Trajectory, drive
from selfnav.sim.compass import CompassConfig
from selfnav.sim.lidar import LidarConfig

DECISIONS = 250


@pytest.fixture(scope="module")
def worlds():
    return [World.generate(seed=0), World.generate(seed=UNSEEN_WORLD_SEED)]


@pytest.fixture(scope="module")
def cnn(tmp_path_factory, worlds):
    """An untrained 2-row network with batch norm from real scans: it turns and collides."""
    torch = pytest.importorskip("torch", reason="building a network needs the train extra")
    from calibrated_models import calibrated_model

    from selfnav import scan_to_image
    from selfnav.model.spec import ModelSpec

    torch.set_num_threads(1)  # a busy 2-core machine: threads only wait for each other
    rng = np.random.default_rng(0)
    poses = rng.uniform([1, 1, -np.pi], [19, 99, np.pi], (400, 3))
    poses = poses[[worlds[0].is_free(p[:2]) for p in poses]]
    scans = Simulator(worlds[0]).scan_many(poses)
    images = scan_to_image(scans, (90 - np.degrees(poses[:, 2])) % 360, 0.0)
    path = tmp_path_factory.mktemp("cnn") / "m"
    return str(calibrated_model(path, ModelSpec(rows=2), images, 3))


def _same(a: Trajectory, b: Trajectory) -> None:
    for f in dataclasses.fields(Trajectory):
        assert np.array_equal(getattr(a, f.name), getattr(b, f.name), equal_nan=True), f.name


def _sims(worlds, **kwargs):
    return [Simulator(w, seed=s, **kwargs) for w in worlds for s in (0, 7)]


@pytest.mark.parametrize("start", ["random", "initial"])
def test_a_batched_cnn_drives_every_run_as_drive_does(cnn, worlds, start):
    alone = [drive(s, load_controller(cnn), DECISIONS, start=start) for s in _sims(worlds)]
    together = drive_together(_sims(worlds), load_controller(cnn), DECISIONS, start)
    for a, b in zip(alone, together, strict=True):
        _same(a, b)
    assert sum(t.resets.sum() for t in together) > 4  # the runs collide and start again


@pytest.mark.parametrize(
    "kwargs",
    [
        {"lidar": LidarConfig(noise=True, dropout_prob=0.01), "compass": CompassConfig(2.0)},
        {"realism": "urg04lx", "goal_bearing_deg": 90.0},
    ],
    ids=["noisy-sensors", "realism"],
)
def test_noise_and_realism_come_from_each_runs_own_generator(cnn, worlds, kwargs):
    alone = [drive(s, load_controller(cnn), DECISIONS) for s in _sims(worlds, **kwargs)]
    together = drive_together(_sims(worlds, **kwargs), load_controller(cnn), DECISIONS)
    for a, b in zip(alone, together, strict=True):
        _same(a, b)


@pytest.mark.parametrize("name", ["vfh", "random", "expert"])
def test_per_run_controllers_in_lockstep_drive_as_alone(worlds, name):
    def controllers(sims):
        opts = [{"sim": s} if name == "expert" else {"seed": k} for k, s in enumerate(sims)]
        return [load_controller(name, **(o if name != "vfh" else {})) for o in opts]

    sims = _sims(worlds)
    alone = [drive(s, c, 120) for s, c in zip(sims, controllers(sims), strict=True)]
    sims = _sims(worlds)
    together = drive_together(sims, controllers(sims), 120, track=name == "expert")
    for a, b in zip(alone, together, strict=True):
        _same(a, b)


def test_bad_lockstep_arguments_are_refused(worlds):
    with pytest.raises(ValueError, match="one controller per run"):
        drive_together(_sims(worlds), [load_controller("vfh")], 10)
    with pytest.raises(ValueError, match="decisions"):
        drive_together(_sims(worlds), load_controller("vfh"), 0)


def test_evaluate_gives_each_run_what_it_gives_alone(cnn, worlds, tmp_path):
    e = evaluate(cnn, seeds=2, decisions=DECISIONS, unseen_worlds=1, options={"output_bias": 0.1})
    runs = [*e.runs, *e.unseen[0][1]]
    for world, r in zip([worlds[0]] * 2 + [worlds[1]] * 2, runs, strict=True):
        sim = Simulator(world, seed=r.seed)
        alone = drive(sim, load_controller(cnn, output_bias=0.1), DECISIONS)
        _same(alone, r.trajectory)
        planner = shortest_paths(world, sim.robot.bumper_extent_m, 0.0)
        assert r.metrics == run_metrics(alone, 0.0, planner.length)
    # Two workers split the lockstep: metrics.json is the same but for the timings.
    reports = []
    for workers in (1, 2):
        out = tmp_path / f"w{workers}"
        argv = ["evaluate", cnn, "--seeds", "2", "--decisions", "60", "--unseen-worlds", "1"]
        assert main([*argv, "--workers", str(workers), "--out", str(out)]) == 0
        reports.append((out / "metrics.json").read_text())
    assert _untimed(reports[0]) == _untimed(reports[1])


def _untimed(text: str) -> dict:
    import json

    def strip(value):
        if isinstance(value, dict):
            return {k: strip(v) for k, v in value.items() if k != "seconds"}
        if isinstance(value, list):
            return [strip(v) for v in value]
        return value

    return strip(json.loads(text))


def test_runs_with_movers_or_a_goal_point_drive_as_alone(cnn, worlds):
    from selfnav.sim.movers import scatter
    from selfnav.sim.shapes import Goal

    grid = ((x, y) for y in np.arange(15.0, 40.0) for x in np.arange(2.0, 18.0))
    point = next(xy for xy in grid if worlds[1].is_free(xy, 1.0))
    mixed = [
        worlds[0],
        scatter(worlds[0], 4, seed=0),
        dataclasses.replace(worlds[1], goal=Goal(*point, 1.0)),
    ]
    alone = [drive(s, load_controller(cnn), DECISIONS) for s in _sims(mixed)]
    together = drive_together(_sims(mixed), load_controller(cnn), DECISIONS)
    for a, b in zip(alone, together, strict=True):
        _same(a, b)
    assert together[-1].goal_point.size == 3


def test_compiled_runs_resume_across_chunks_and_draw_from_each_runs_generator(
    cnn, worlds, monkeypatch
):
    from selfnav.evaluation import lockstep

    monkeypatch.setattr(lockstep, "PROGRESS_CHUNK", 7)  # progress bars split the run
    alone_sims = _sims(worlds)
    alone = [drive(s, load_controller(cnn), DECISIONS) for s in alone_sims]
    sims = _sims(worlds)
    together = drive_together(sims, load_controller(cnn), DECISIONS, progress=True)
    for a, b in zip(alone, together, strict=True):
        _same(a, b)
    # The resets drew from each simulator's own generator, as many times as drive's did.
    for a, b in zip(alone_sims, sims, strict=True):
        assert a.rng.random() == b.rng.random()
