"""ONNX export and the torch-free deploy runtime: same decisions as torch and numpy."""

import json

import numpy as np
import pytest

onnx = pytest.importorskip("onnx", reason="the onnx extra")
pytest.importorskip("onnxruntime", reason="the deploy extra")
torch = pytest.importorskip("torch", reason="the train extra")

from calibrated_models import calibrated_model
from onnx import TensorProto, helper

from selfnav import Simulator, World, scan_to_image
from selfnav.cli import main
from selfnav.model.onnx import SPEC_KEY, OnnxNet
from selfnav.model.spec import ModelError, ModelSpec
from selfnav.model.store import load_model
from selfnav.model.torch_net import SelfNavCNN


def _random_model(tmp_path, rows, images=None, seed=0):
    """An untrained network with real input mean and batch-norm statistics of ``images``."""
    if images is None:
        images = np.random.default_rng(seed).integers(0, 256, (256, rows, 67), dtype=np.uint8)
    return calibrated_model(tmp_path / f"model{rows}", ModelSpec(rows=rows), images, seed)


@pytest.fixture(scope="module")
def scenes():
    world = World.generate(seed=0)
    sim = Simulator(world, seed=0)
    rng = np.random.default_rng(1)
    poses = []
    while len(poses) < 200:
        p = (rng.uniform(1, 19), rng.uniform(1, 99), rng.uniform(-np.pi, np.pi))
        if world.is_free(p[:2]):
            poses.append(p)
    poses = np.array(poses)
    bearings = (90 - np.degrees(poses[:, 2])) % 360
    return sim.scan_many(poses), bearings


@pytest.mark.parametrize("rows", [1, 2])
def test_exported_onnx_decides_like_torch_and_numpy_on_every_test_scan(tmp_path, scenes, rows):
    ranges, bearings = scenes
    images = scan_to_image(ranges, bearings, 0.0, rows=rows)
    model_dir = _random_model(tmp_path, rows, images)
    out = tmp_path / f"m{rows}.onnx"
    assert main(["export", str(model_dir), "--onnx", str(out)]) == 0
    onnx_p = OnnxNet(out).probabilities(images)
    model = load_model(model_dir)
    numpy_p = model.numpy_net().probabilities(images)
    with torch.no_grad():
        torch_p = torch.softmax(
            SelfNavCNN.from_tensors(model.spec, model.tensors)(torch.from_numpy(images)), dim=-1
        ).numpy()
    np.testing.assert_allclose(onnx_p, torch_p, atol=1e-5)
    np.testing.assert_array_equal(onnx_p.argmax(1), torch_p.argmax(1))
    np.testing.assert_array_equal(onnx_p.argmax(1), numpy_p.argmax(1))
    assert len(set(torch_p.argmax(1))) > 1  # the scenes exercise more than one decision


def test_the_spec_travels_in_the_onnx_metadata(tmp_path):
    out = tmp_path / "m.onnx"
    main(["export", str(_random_model(tmp_path, 2)), "--onnx", str(out)])
    net = OnnxNet(out)
    assert net.spec == ModelSpec(rows=2)
    with pytest.raises(ModelError, match="2x67 model"):
        net.probabilities(np.zeros((1, 67), dtype=np.uint8))


def _foreign_onnx(path, shape, with_spec):
    node = helper.make_node("Identity", ["image"], ["probabilities"])
    graph = helper.make_graph(
        [node],
        "other",
        [helper.make_tensor_value_info("image", TensorProto.UINT8, shape)],
        [helper.make_tensor_value_info("probabilities", TensorProto.UINT8, shape)],
    )
    proto = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    proto.ir_version = 8
    if with_spec:
        helper.set_model_props(proto, {SPEC_KEY: json.dumps(ModelSpec(rows=2).to_dict())})
    onnx.save(proto, path)
    return path


def test_an_onnx_file_of_another_shape_or_origin_is_refused_clearly(tmp_path):
    with pytest.raises(ModelError, match="does not match a 2x67 selfnav model"):
        OnnxNet(_foreign_onnx(tmp_path / "a.onnx", ["n", 3, 40], with_spec=True))
    with pytest.raises(ModelError, match="not a selfnav model"):
        OnnxNet(_foreign_onnx(tmp_path / "b.onnx", ["n", 2, 67], with_spec=False))
    (tmp_path / "c.onnx").write_bytes(b"not onnx at all")
    with pytest.raises(ModelError, match="not a readable ONNX model"):
        OnnxNet(tmp_path / "c.onnx")
    assert main(["export", str(tmp_path), "--onnx", str(tmp_path / "d.onnx")]) == 2


def test_load_controller_drives_with_an_onnx_file_like_the_model_directory(tmp_path, scenes):
    from selfnav import load_controller

    ranges, bearings = scenes
    model_dir = _random_model(tmp_path, 1, scan_to_image(ranges, bearings, 0.0, rows=1))
    out = tmp_path / "m.onnx"
    main(["export", str(model_dir), "--onnx", str(out)])
    for bias in (None, 0.1):
        from_dir = load_controller(str(model_dir), output_bias=bias)
        from_onnx = load_controller(str(out), output_bias=bias)
        assert [
            from_onnx.decide(r, b) for r, b in zip(ranges[:50], bearings[:50], strict=True)
        ] == [from_dir.decide(r, b) for r, b in zip(ranges[:50], bearings[:50], strict=True)]
