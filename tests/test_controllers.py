"""Controllers behind one call (SPEC section 8): names, models, biases, bad scans."""

from __future__ import annotations

import numpy as np
import pytest
from synthetic_records import make_records

import selfnav
import selfnav.model
from selfnav import Decision, Simulator, World, load_controller
from selfnav.controllers.cnn import CNNController, OutputBiasTable
from selfnav.data.training_sets import build_training_set
from selfnav.evaluation.metrics import run_metrics
from selfnav.evaluation.rollout import drive
from selfnav.model import ModelSpec
from selfnav.model.training import TrainConfig, train_and_save

OPEN = np.full(667, np.inf)  # nothing within range anywhere (REP 117 +inf)
CLASSICAL = ("vfh", "potential-field", "greedy")


@pytest.fixture(scope="module")
def world():
    return World.generate(seed=0)


@pytest.fixture(scope="module")
def model_dirs(tmp_path_factory):
    pytest.importorskip("torch", reason="training needs the train extra")
    records = make_records(100, seed=21)
    out = {}
    for rows in (1, 2):
        data = build_training_set(records, rows=rows, per_decision=120, seed=0)
        config = TrainConfig(learning_rate=1e-2, epochs=1, batch_size=32, threads=1)
        out[rows] = train_and_save(
            data, ModelSpec(rows=rows), tmp_path_factory.mktemp(f"m{rows}"), config
        )
    return out


def test_load_controller_is_public():
    assert selfnav.load_controller is load_controller


@pytest.mark.parametrize("name", ["random", "vfh", "potential-field", "greedy"])
def test_every_named_controller_decides(name, world):
    sim = Simulator(world, seed=0)
    c = load_controller(name)
    assert isinstance(c.decide(sim.scan(), sim.bearing_deg, 0.0), Decision)


def test_unknown_name_lists_the_valid_ones():
    with pytest.raises(ValueError, match="expected one of expert, greedy, potential-field"):
        load_controller("teleport")


def test_a_directory_without_a_model_is_not_a_controller(tmp_path):
    with pytest.raises(ValueError, match=r"no model\.json"):
        load_controller(str(tmp_path))


def test_bad_options_are_a_clear_error():
    with pytest.raises(ValueError, match="bad options"):
        load_controller("vfh", wings=2)


def test_expert_needs_the_simulator():
    with pytest.raises(ValueError, match="sim="):
        load_controller("expert")


def test_expert_drives_from_the_simulator(world):
    pytest.importorskip("selfnav.controllers.expert")
    sim = Simulator(world, seed=0)
    c = load_controller("expert", sim=sim)
    assert isinstance(c.decide(sim.scan(), sim.bearing_deg), Decision)


def test_random_is_seeded():
    ra, rb = load_controller("random", seed=4), load_controller("random", seed=4)
    assert [ra.decide(OPEN, 0.0) for _ in range(50)] == [rb.decide(OPEN, 0.0) for _ in range(50)]


@pytest.mark.parametrize("name", CLASSICAL)
def test_in_the_open_classical_controllers_head_for_the_goal(name):
    c = load_controller(name)
    assert c.decide(OPEN, 0.0, 0.0) is Decision.STRAIGHT
    assert c.decide(OPEN, 90.0, 0.0) is Decision.LEFT  # goal on the left (sector E)
    assert c.decide(OPEN, 270.0, 0.0) is Decision.RIGHT
    assert c.decide(OPEN, 0.0, 90.0) is Decision.RIGHT  # the goal bearing is a parameter


@pytest.mark.parametrize("name", ("vfh", "potential-field"))
def test_classical_controllers_avoid_a_wall_ahead(name):
    angles = selfnav.LidarConfig().angles()
    # A wall 0.7 m ahead, across the robot's path: x = 0.7 in the robot frame.
    with np.errstate(divide="ignore"):
        r = np.where(np.cos(angles) > 0.05, 0.7 / np.cos(angles), np.inf)
    r = np.where(r > 5.6, np.inf, r)
    assert load_controller(name).decide(r, 0.0) is not Decision.STRAIGHT


@pytest.mark.parametrize("name", ("vfh", "potential-field"))
def test_classical_controllers_drive_the_arena_mostly_without_collisions(name, world):
    m = run_metrics(drive(Simulator(world, seed=1), load_controller(name), 300))
    assert m.collision_avoidance > 0.9
    assert m.direction > 0.5


@pytest.mark.parametrize("name", ["vfh", "potential-field", "model"])
def test_bad_scans_are_clear_errors(name, model_dirs):
    c = load_controller(str(model_dirs[2]) if name == "model" else name)
    with pytest.raises(ValueError, match="667"):
        c.decide(np.ones(666), 0.0)
    with pytest.raises(ValueError, match="finite"):
        c.decide(OPEN, float("nan"))
    with pytest.raises(ValueError, match="negative"):
        c.decide(np.full(667, -1.0), 0.0)


@pytest.mark.parametrize("name", [*CLASSICAL, "model"])
def test_rep117_values_are_read_by_their_meaning(name, model_dirs):
    c = load_controller(str(model_dirs[2]) if name == "model" else name)
    scan = np.full(667, 2.0)
    scan[::7] = np.inf  # nothing in range
    scan[1::7] = np.nan  # invalid: a few dropouts are fine
    scan[2::50] = -np.inf  # closer than the minimum range
    assert isinstance(c.decide(scan, 0.0), Decision)


def test_cnn_reads_nan_and_inf_as_rep117_says(model_dirs):
    c = load_controller(str(model_dirs[1]))
    scan = np.full(667, 1.0)
    scan[::10] = np.inf
    assert (c.image(scan, 0.0)[0] == 255).all()
    scan[::10] = -np.inf
    assert (c.image(scan, 0.0)[0] == 0).all()
    scan[::10] = np.nan
    scan[5::10] = np.nan
    assert (c.image(scan, 0.0)[0] == 255).all()


def test_cnn_refuses_a_scan_that_is_mostly_invalid(model_dirs):
    c = load_controller(str(model_dirs[2]))
    with pytest.raises(ValueError, match="faulty"):
        c.decide(np.full(667, np.nan), 0.0)


def test_output_bias_table_east_row_is_the_papers():
    t = OutputBiasTable()
    np.testing.assert_allclose(t.factors(90.0, 0.1), [1.0, 1.2, 0.8])
    np.testing.assert_allclose(t.factors(0.0, 0.1), [1.2, 1.0, 1.0])
    np.testing.assert_allclose(t.factors(-90.0, 0.1), [1.0, 0.8, 1.2])
    np.testing.assert_allclose(t.factors(175.0, 0.1), [0.8, 1.2, 1.0])
    np.testing.assert_allclose(t.factors(-175.0, 0.1), [0.8, 1.0, 1.2])
    np.testing.assert_allclose(t.factors(90.0, 0.0), [1.0, 1.0, 1.0])


def test_output_bias_table_is_configuration():
    flipped = OutputBiasTable({k: ((1, 0), (1, 0), (1, 0)) for k in ("N", "E", "W", "S+", "S-")})
    np.testing.assert_allclose(flipped.factors(90.0, 0.25), [1, 1, 1])
    with pytest.raises(ValueError, match="rows"):
        OutputBiasTable({"N": ((1, 0), (1, 0), (1, 0))})


def test_output_bias_turns_the_papers_example_north(model_dirs):
    # Facing east, network output (0.45, 0.40, 0.15): argmax goes straight, x = 0.1 turns left.
    # The torch backend runs its outputs through ``_outputs`` (the numpy one decides in one
    # compiled call, checked against it in test_fused.py).
    plain = CNNController(model_dirs[1], backend="torch")
    biased = CNNController(model_dirs[1], output_bias=0.1, backend="torch")
    for c in (plain, biased):
        c._outputs = lambda image: np.array([0.45, 0.40, 0.15])
    assert plain.decide(OPEN, 90.0) is Decision.STRAIGHT
    assert biased.decide(OPEN, 90.0) is Decision.LEFT
    assert load_controller(str(model_dirs[1]), output_bias=0.1).output_bias == 0.1
    with pytest.raises(ValueError, match="output_bias"):
        CNNController(model_dirs[1], output_bias=-1)


def test_cnn_backends_agree(model_dirs, world):
    sim = Simulator(world, seed=2)
    fast = CNNController(model_dirs[2])
    ref = CNNController(model_dirs[2], backend="torch")
    for pose in np.random.default_rng(0).uniform([1, 1, -3], [19, 99, 3], (40, 3)):
        scan = sim.scan_many(pose[None])[0]
        bearing = float(selfnav.yaw_to_bearing_deg(pose[2]))
        np.testing.assert_allclose(
            fast.probabilities(scan, bearing), ref.probabilities(scan, bearing), atol=1e-5
        )
        assert fast.decide(scan, bearing) is ref.decide(scan, bearing)


@pytest.mark.parametrize("rows", [1, 2])
@pytest.mark.parametrize("downsampling", ["stride", "min"])
def test_cnn_images_are_the_papers_pixels(rows, downsampling, model_dirs, world, tmp_path):
    import shutil

    from selfnav.data.images import scan_to_image

    path = tmp_path / "m"
    shutil.copytree(model_dirs[rows], path)
    model = selfnav.model.load_model(path)
    model.spec = ModelSpec(rows=rows, downsampling=downsampling)
    c = CNNController(model)
    sim = Simulator(world, seed=3)
    rng = np.random.default_rng(1)
    for pose in rng.uniform([1, 1, -3], [19, 99, 3], (30, 3)):
        scan = sim.scan_many(pose[None])[0]
        scan[rng.random(667) < 0.05] = np.nan
        scan[rng.random(667) < 0.02] = -np.inf
        bearing, goal = rng.uniform(0, 360), rng.uniform(-180, 180)
        expected = scan_to_image(scan, bearing, goal, rows=rows, downsampling=downsampling)
        assert np.array_equal(c.image(scan, bearing, goal), expected)
