"""The compiled per-decision path: every decision as the torch and numpy references make it."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="the torch reference needs the train extra")

from calibrated_models import calibrated_model

from selfnav import Simulator, World, scan_to_image
from selfnav.controllers.cnn import CNNController
from selfnav.model.spec import DecisionRule, ModelSpec

KINDS = [(1, "softmax"), (2, "softmax"), (2, "multilabel")]


@pytest.fixture(scope="module", autouse=True)
def one_torch_thread():
    """Batch-1 torch calls on a busy 2-core machine: threads only wait for each other."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="module")
def scenes():
    """Scans of free arena poses (a few dropouts), their bearings and random goal bearings."""
    world = World.generate(seed=0)
    rng = np.random.default_rng(5)
    poses = []
    while len(poses) < 120:
        p = rng.uniform([1, 1, -np.pi], [19, 99, np.pi])
        if world.is_free(p[:2]):
            poses.append(p)
    poses = np.array(poses)
    scans = Simulator(world, seed=0).scan_many(poses)
    scans[rng.random(scans.shape) < 0.03] = np.nan
    bearings = (90 - np.degrees(poses[:, 2])) % 360
    goals = rng.uniform(-180, 180, len(poses))
    return scans, bearings, goals


@pytest.fixture(scope="module")
def models(tmp_path_factory, scenes):
    """Untrained networks whose input mean and batch norm come from the scenes' images."""
    scans, bearings, _ = scenes
    out = {}
    for rows, heads in KINDS:
        images = scan_to_image(scans, bearings, 0.0, rows=rows)
        rule = {"decision_rule": DecisionRule(safe_threshold=0.5).to_dict()}
        path = tmp_path_factory.mktemp(f"{heads}{rows}") / "m"
        spec = ModelSpec(rows=rows, heads=heads)
        out[rows, heads] = calibrated_model(path, spec, images, rows, rule)
    return out


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("bias", [None, 0.2])
def test_compiled_decisions_are_the_torch_and_numpy_references(models, scenes, kind, bias):
    scans, bearings, goals = scenes
    fast = CNNController(models[kind], output_bias=bias)
    ref = CNNController(models[kind], output_bias=bias, backend="torch")
    allowed = np.random.default_rng(1).random((len(scans), 3)) < 0.7
    got, expected, vetoed = [], [], []
    for scan, bearing, goal, mask in zip(scans, bearings, goals, allowed, strict=True):
        got.append(fast.decide(scan, bearing, goal))
        expected.append(ref.decide(scan, bearing, goal))
        if mask.any():
            pick = fast.choose(scan, bearing, goal, mask)
            assert pick is ref.choose(scan, bearing, goal, mask)
            vetoed.append(mask[int(pick) - 1])
    assert got == expected
    assert all(vetoed)
    assert len(set(got)) == 3  # the scenes exercise every move
    if bias is None:  # the numpy batch path, with no bias to apply
        images = np.stack(
            [fast.image(s, b, g) for s, b, g in zip(scans, bearings, goals, strict=True)]
        )
        assert [int(d) for d in got] == fast.decide_images(images).tolist()


@pytest.mark.parametrize("kind", KINDS)
def test_decide_many_is_decide_scan_by_scan(models, scenes, kind):
    scans, bearings, goals = scenes
    c = CNNController(models[kind], output_bias=0.1)
    many = c.decide_many(scans, bearings, goals)
    assert many.tolist() == [
        int(c.decide(*scene)) for scene in zip(scans, bearings, goals, strict=True)
    ]
    broken = scans.copy()
    broken[7] = -1.0
    with pytest.raises(ValueError, match="negative"):
        c.decide_many(broken, bearings, goals)
    broken[7] = np.nan
    with pytest.raises(ValueError, match="faulty"):
        c.decide_many(broken, bearings, goals)
    with pytest.raises(ValueError, match="667"):
        c.decide_many(scans[:, :600], bearings, goals)


def test_the_compiled_forward_pass_is_the_numpy_batch_path(models, scenes):
    scans, bearings, goals = scenes
    net = CNNController(models[2, "softmax"]).model.numpy_net()
    images = np.stack(
        [scan_to_image(*scene, rows=2) for scene in zip(scans, bearings, goals, strict=True)]
    )
    batch = net.logits(images)
    one_by_one = np.stack([net.logits(image) for image in images])
    np.testing.assert_allclose(one_by_one, batch, rtol=1e-5, atol=1e-5)
    assert one_by_one.dtype == np.float32
