"""The CNN (SPEC section 7): shapes, determinism, numpy == torch, safetensors on disk."""

from __future__ import annotations

import json
import subprocess
import sys
import warnings

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="training needs the train extra")

from synthetic_records import make_records

from selfnav.data.training_sets import build_training_set
from selfnav.model import ModelError, ModelSpec, NumpyCNN, load_model, save_model
from selfnav.model.store import META_FILE, WEIGHTS_FILE
from selfnav.model.torch_net import SelfNavCNN
from selfnav.model.training import TrainConfig, profile, train, train_and_save, train_group

TINY = TrainConfig(learning_rate=1e-2, epochs=2, batch_size=32, threads=1, seed=0)


@pytest.fixture(scope="module")
def records():
    return make_records(120, seed=11)


@pytest.fixture(scope="module")
def sets(records):
    return {
        rows: build_training_set(records, rows=rows, per_decision=160, seed=1) for rows in (1, 2)
    }


@pytest.fixture(scope="module")
def models(sets, tmp_path_factory):
    out = {}
    for rows, data in sets.items():
        path = tmp_path_factory.mktemp(f"model{rows}")
        out[rows] = train_and_save(data, ModelSpec(rows=rows), path, TINY)
    return out


@pytest.mark.parametrize("rows", [1, 2])
def test_network_shapes(rows):
    spec = ModelSpec(rows=rows)
    net = SelfNavCNN(spec).eval()
    out = net(torch.zeros(5, rows, 67, dtype=torch.uint8))
    assert out.shape == (5, 3)
    assert {k: tuple(v.shape) for k, v in net.tensors().items()} == spec.tensor_shapes()
    assert spec.tensor_shapes()["fc.weight"] == (3, 32 * 16)


def test_same_seed_same_weights_other_seed_other_weights(sets):
    a = train(sets[2], ModelSpec(rows=2), TINY).tensors
    b = train(sets[2], ModelSpec(rows=2), TINY).tensors
    c = train(
        sets[2], ModelSpec(rows=2), profile("quick", epochs=2, batch_size=32, threads=1, seed=1)
    ).tensors
    assert all(np.array_equal(a[k], b[k]) for k in a)
    assert not all(np.array_equal(a[k], c[k]) for k in a)


@pytest.mark.parametrize("rows", [1, 2])
def test_a_group_trains_each_network_as_alone_bit_for_bit(records, rows):
    # Three sets of one size (other draws), three seeds: the sweep's shape in miniature.
    datas = [build_training_set(records, rows=rows, per_decision=160, seed=s) for s in (1, 2, 3)]
    configs = [TrainConfig(learning_rate=1e-2, epochs=2, batch_size=32, seed=s) for s in (0, 4, 7)]
    spec = ModelSpec(rows=rows)
    grouped = train_group(datas, spec, configs)
    for data, config, got in zip(datas, configs, grouped, strict=True):
        alone = train(data, spec, config)
        assert alone.tensors.keys() == got.tensors.keys()
        assert all(np.array_equal(alone.tensors[k], got.tensors[k]) for k in alone.tensors)
        assert alone.curves == got.curves
        assert got.summary["group_size"] == 3
        assert got.summary["final_val_accuracy"] == alone.summary["final_val_accuracy"]
    assert not np.array_equal(grouped[0].tensors["fc.weight"], grouped[1].tensors["fc.weight"])


def test_a_group_refuses_networks_that_cannot_step_together(sets, records):
    spec = ModelSpec(rows=2)
    with pytest.raises(ValueError, match="every training setting but seed"):
        train_group([sets[2], sets[2]], spec, [TINY, TrainConfig(epochs=3, batch_size=32)])
    smaller = build_training_set(records, rows=2, per_decision=100, seed=1)
    with pytest.raises(ValueError, match="sets of one size"):
        train_group([sets[2], smaller], spec, [TINY, TINY])
    with pytest.raises(ValueError, match="one config"):
        train_group([sets[2]], spec, [TINY, TINY])


@pytest.mark.parametrize("rows", [1, 2])
def test_numpy_path_decides_like_torch_on_every_scan(models, records, rows):
    model = load_model(models[rows])
    net = SelfNavCNN.from_tensors(model.spec, model.tensors)
    data = build_training_set(records, rows=rows, per_decision=200, seed=3)
    with torch.no_grad():
        expected = net(torch.from_numpy(data.images)).numpy()
    got = model.numpy_net().logits(data.images)
    np.testing.assert_allclose(got, expected, rtol=1e-4, atol=1e-4)
    assert np.array_equal(got.argmax(1), expected.argmax(1))
    # One image at a time gives the same as the batch.
    np.testing.assert_allclose(model.numpy_net().logits(data.images[0]), got[0], rtol=1e-5)


def test_numpy_path_with_random_batch_norm_statistics():
    spec = ModelSpec(rows=2)
    torch.manual_seed(0)
    net = SelfNavCNN(spec)
    with torch.no_grad():
        net.input_mean.uniform_(50, 200)
        for bn in (net.bn1, net.bn2, net.bn3):
            bn.running_mean.normal_()
            bn.running_var.uniform_(0.5, 2.0)
            bn.weight.normal_()
            bn.bias.normal_()
    net.eval()
    x = np.random.default_rng(0).integers(0, 256, (64, 2, 67)).astype(np.uint8)
    with torch.no_grad():
        expected = net(torch.from_numpy(x)).numpy()
    np.testing.assert_allclose(NumpyCNN(spec, net.tensors()).logits(x), expected, atol=1e-4)


def test_model_directory_round_trip(models):
    path = models[2]
    assert {p.name for p in path.iterdir()} >= {WEIGHTS_FILE, META_FILE, "curves.csv"}
    model = load_model(path)
    meta = model.metadata
    assert meta["format"] == "selfnav-model/1"
    assert meta["image"]["type"] == "2x67" and meta["image"]["downsampling"] == "stride"
    assert "lidar_row" in meta["pixels"] and "compass" in meta["goal_handling"]
    assert meta["training"]["set"]["counts"]["N_STRAIGHT"]["quota"] == 40
    assert meta["seed"] == 0 and "torch" in meta["versions"]
    again = save_model(path.parent / "copy", model.spec, model.tensors, meta)
    copy = load_model(again)
    assert all(np.array_equal(copy.tensors[k], model.tensors[k]) for k in model.tensors)
    # safetensors: an 8-byte header length, then a JSON header; no pickle anywhere.
    raw = (path / WEIGHTS_FILE).read_bytes()
    header = json.loads(raw[8 : 8 + int.from_bytes(raw[:8], "little")])
    assert "conv1.weight" in header
    assert b"\x80\x04" not in raw[:2]


def test_curves_have_a_row_per_iteration(models):
    lines = (models[1] / "curves.csv").read_text().splitlines()
    assert lines[0] == "iteration,epoch,train_loss,train_accuracy,val_loss,val_accuracy"
    meta = load_model(models[1]).metadata["training"]
    assert len(lines) - 1 == meta["iterations"]
    assert meta["final_val_accuracy"] is not None


def test_a_1x67_model_refuses_a_2x67_image(models):
    net = load_model(models[1]).numpy_net()
    with pytest.raises(ModelError, match="1x67 model"):
        net.logits(np.zeros((2, 67), np.uint8))


def _copy(model_dir, tmp_path):
    import shutil

    dst = tmp_path / "m"
    shutil.copytree(model_dir, dst)
    return dst


def test_corrupted_weights_are_refused(models, tmp_path):
    path = _copy(models[2], tmp_path)
    raw = bytearray((path / WEIGHTS_FILE).read_bytes())
    raw[-5] ^= 0xFF
    (path / WEIGHTS_FILE).write_bytes(bytes(raw))
    with pytest.raises(ModelError, match="corrupted"):
        load_model(path)


def test_truncated_weights_are_refused_even_without_a_checksum(models, tmp_path):
    path = _copy(models[2], tmp_path)
    raw = (path / WEIGHTS_FILE).read_bytes()
    (path / WEIGHTS_FILE).write_bytes(raw[: len(raw) // 2])
    meta = json.loads((path / META_FILE).read_text())
    del meta["weights"]["sha256"]
    (path / META_FILE).write_text(json.dumps(meta))
    with pytest.raises(ModelError, match="safetensors"):
        load_model(path)


def test_a_newer_format_is_refused(models, tmp_path):
    path = _copy(models[2], tmp_path)
    meta = json.loads((path / META_FILE).read_text())
    meta["format"] = "selfnav-model/2"
    (path / META_FILE).write_text(json.dumps(meta))
    with pytest.raises(ModelError, match="newer"):
        load_model(path)


def test_wrong_tensors_are_named(models, tmp_path):
    model = load_model(models[2])
    tensors = dict(model.tensors)
    tensors["fc.weight"] = np.zeros((3, 10), np.float32)
    with pytest.raises(ModelError, match=r"fc\.weight"):
        save_model(tmp_path / "bad", model.spec, tensors)
    del tensors["fc.weight"]
    with pytest.raises(ModelError, match="missing"):
        save_model(tmp_path / "bad", model.spec, tensors)


def test_inference_needs_no_torch(models):
    code = (
        "import sys; sys.modules['torch'] = None\n"
        "import numpy as np, selfnav\n"
        f"c = selfnav.load_controller({str(models[2])!r})\n"
        "print(c.decide(np.full(667, np.inf), 0.0).name)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() in {"STRAIGHT", "LEFT", "RIGHT"}


def test_training_kernels_are_pinned_before_torch_unless_the_user_chose():
    # What selfnav sets before it imports torch, and a user's own choice left alone.
    code = (
        "import os, sys; os.environ['MKL_CBWR'] = 'COMPATIBLE'\n"
        "import selfnav.model\n"
        "print('torch' in sys.modules, os.environ['MKL_CBWR'], os.environ['ATEN_CPU_CAPABILITY'],"
        " os.environ['ONEDNN_MAX_CPU_ISA'])\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "COMPATIBLE", "avx2", "AVX2"]


def test_a_hopeless_safety_logit_reads_zero_without_a_warning():
    spec = ModelSpec(rows=2, heads="multilabel")
    torch.manual_seed(0)
    net = SelfNavCNN(spec)
    tensors = net.tensors()
    tensors["fc.bias"] = tensors["fc.bias"] - np.float32(1e4)  # every logit far below -88
    x = np.random.default_rng(0).integers(0, 256, (4, 2, 67)).astype(np.uint8)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        out = NumpyCNN(spec, tensors).outputs(x)
    assert np.all(out[:, :3] == 0.0)
