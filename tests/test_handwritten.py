"""The hand-written training step (issue 13): autograd's function and gradients, deterministic."""

from __future__ import annotations

import copy
import gc
import hashlib
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="training needs the train extra")

from synthetic_records import make_records

from selfnav.data.training_sets import LabelledSet, build_training_set
from selfnav.model import ModelSpec
from selfnav.model.handwritten import HandwrittenStep
from selfnav.model.torch_net import SelfNavCNN
from selfnav.model.training import TrainConfig, train, train_group

TINY = TrainConfig(learning_rate=1e-2, epochs=2, batch_size=32, seed=0)


def _pair(spec: ModelSpec, seed: int = 0):
    torch.manual_seed(seed)
    net = SelfNavCNN(spec)
    with torch.no_grad():  # batch norm away from its initial 1 and 0, so that it counts
        for bn in (net.bn1, net.bn2, net.bn3):
            bn.weight.uniform_(0.5, 1.5)
            bn.bias.uniform_(-0.5, 0.5)
    return net, copy.deepcopy(net)


def _loss(spec: ModelSpec, out, n: int):
    g = torch.Generator().manual_seed(3)
    if spec.heads == "softmax":
        return torch.nn.functional.cross_entropy(out, torch.randint(0, 3, (n,), generator=g))
    return (out * torch.randn(n, spec.outputs, generator=g)).sum()


@pytest.mark.parametrize(
    "spec", [ModelSpec(rows=1), ModelSpec(rows=2), ModelSpec(rows=2, heads="multilabel")]
)
def test_the_step_gives_autograds_logits_gradients_and_statistics(spec):
    reference, net = _pair(spec)
    n = 40
    centred = torch.randn(n, spec.rows, spec.width, generator=torch.Generator().manual_seed(1))
    centred = 60 * centred
    reference.train()
    expected = reference.forward_centred(centred)
    _loss(spec, expected, n).backward()

    step = HandwrittenStep(net)
    out = step.forward(centred).requires_grad_()
    _loss(spec, out, n).backward()
    step.backward(out.grad)

    assert torch.allclose(out, expected, rtol=1e-4, atol=1e-4)
    for (name, p), q in zip(reference.named_parameters(), net.parameters(), strict=True):
        scale = float(p.grad.abs().max())
        if name.startswith("conv") and name.endswith("bias"):
            # Batch norm cancels a conv bias: its gradient is rounding noise in both.
            assert float(q.grad.abs().max()) < 1e-5 * max(1.0, scale) + 1e-6
            continue
        assert torch.allclose(q.grad, p.grad, rtol=1e-3, atol=1e-4 * scale), name
    for name, buffer in reference.named_buffers():
        assert torch.allclose(net.get_buffer(name).float(), buffer.float(), rtol=1e-4), name


@pytest.mark.parametrize("rows", [1, 2])
def test_the_evaluation_pass_is_the_modules(rows):
    spec = ModelSpec(rows=rows)
    reference, net = _pair(spec, seed=2)
    with torch.no_grad():
        for bn in (reference.bn1, reference.bn2, reference.bn3):
            bn.running_mean.uniform_(-2, 2)
            bn.running_var.uniform_(0.5, 3)
    net.load_state_dict(reference.state_dict())
    centred = 60 * torch.randn(33, rows, spec.width, generator=torch.Generator().manual_seed(4))
    with torch.no_grad():
        expected = reference.eval().forward_centred(centred)
    got = HandwrittenStep(net).forward(centred, training=False)
    assert torch.allclose(got, expected, rtol=1e-4, atol=1e-4)
    assert all(torch.equal(a, b) for a, b in zip(net.buffers(), reference.buffers(), strict=True))


@pytest.fixture(scope="module")
def data():
    return build_training_set(make_records(120, seed=11), rows=2, per_decision=160, seed=1)


def _digest(tensors: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for name in sorted(tensors):
        h.update(name.encode() + np.ascontiguousarray(tensors[name]).tobytes())
    return h.hexdigest()


def test_both_engines_train_the_same_network_up_to_rounding(data):
    spec = ModelSpec(rows=2)
    hand = train(data, spec, TINY, engine="handwritten")
    auto = train(data, spec, TINY, engine="autograd")
    assert hand.summary["iterations"] == auto.summary["iterations"]
    for name, value in auto.tensors.items():
        scale = float(np.abs(value).max())
        if name.startswith("conv") and name.endswith("bias"):  # rounding noise in both
            assert scale < 1e-6 and float(np.abs(hand.tensors[name]).max()) < 1e-6
            continue
        assert np.allclose(hand.tensors[name], value, rtol=1e-2, atol=1e-2 * scale), name
    assert abs(hand.summary["final_val_accuracy"] - auto.summary["final_val_accuracy"]) <= 0.02


def test_the_handwritten_engine_gives_the_same_weights_in_a_fresh_process(data):
    # Here with torch's deterministic algorithms on, there without them (the engine
    # leaves the flag alone and does not import torch._inductor): the same weights.
    torch.use_deterministic_algorithms(True)
    try:
        here = _digest(train(data, ModelSpec(rows=2), TINY, engine="handwritten").tensors)
    finally:
        torch.use_deterministic_algorithms(False)
    code = f"""
import hashlib, sys
import numpy as np
sys.path.insert(0, {str(Path(__file__).parent)!r})
from synthetic_records import make_records
from selfnav.data.training_sets import build_training_set
from selfnav.model import ModelSpec
from selfnav.model.training import TrainConfig, train
data = build_training_set(make_records(120, seed=11), rows=2, per_decision=160, seed=1)
config = TrainConfig(**{TINY.__dict__!r})
tensors = train(data, ModelSpec(rows=2), config, engine="handwritten").tensors
h = hashlib.sha256()
for name in sorted(tensors):
    h.update(name.encode() + np.ascontiguousarray(tensors[name]).tobytes())
print(h.hexdigest())
import torch
print("torch._inductor" in sys.modules, torch.are_deterministic_algorithms_enabled())
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == [here, "False", "False"]


#: The tiny network's weights (sha256 over the sorted tensors) since the engine became
#: reproduce's (train3): a faster loop must keep every sum's order, so these bits.
ENGINE_DIGESTS = {
    1: "e906cd5920599f719a8993dd22a0160f065f80c0310fe8bb20e595abcdd337b9",
    2: "91f48d4b089d2472d8130b0acf0483f741ed8fe9d8d93d09e6530f599c817462",
}


@pytest.mark.parametrize("rows", [1, 2])
def test_the_handwritten_engine_keeps_its_weights_bit_for_bit(rows):
    data = build_training_set(make_records(120, seed=11), rows=rows, per_decision=160, seed=1)
    tensors = train(data, ModelSpec(rows=rows), TINY, engine="handwritten").tensors
    assert _digest(tensors) == ENGINE_DIGESTS[rows]


@pytest.mark.parametrize("rows", [1, 2])
def test_a_handwritten_group_trains_each_network_as_alone_bit_for_bit(rows):
    records = make_records(120, seed=11)
    datas = [build_training_set(records, rows=rows, per_decision=160, seed=s) for s in (1, 2)]
    configs = [TrainConfig(learning_rate=1e-2, epochs=2, batch_size=32, seed=s) for s in (0, 4)]
    spec = ModelSpec(rows=rows)
    grouped = train_group(datas, spec, configs, engine="handwritten")
    for data, config, got in zip(datas, configs, grouped, strict=True):
        alone = train(data, spec, config, engine="handwritten")
        assert all(np.array_equal(alone.tensors[k], got.tensors[k]) for k in alone.tensors)
        assert alone.curves == got.curves


def test_adam_trains_by_the_handwritten_engine_too(data):
    config = TrainConfig(learning_rate=1e-3, epochs=1, batch_size=32, optimizer="adam")
    hand = train(data, ModelSpec(rows=2), config, engine="handwritten")
    auto = train(data, ModelSpec(rows=2), config, engine="autograd")
    assert abs(hand.summary["final_val_accuracy"] - auto.summary["final_val_accuracy"]) <= 0.02
    assert not np.array_equal(
        hand.tensors["fc.weight"], SelfNavCNN(ModelSpec(rows=2)).tensors()["fc.weight"]
    )


def _labelled(data) -> LabelledSet:
    """The set's labels as branching labels: the labelled move alone is safe."""
    safe = np.eye(3, dtype=bool)[data.labels]
    return LabelledSet(data.images, safe, np.where(safe, 0.0, np.nan).astype(np.float32))


def test_training_frees_its_step_by_reference_counting_alone(data):
    # The step's maps are the biggest buffers of training: they go when the network is
    # trained, not whenever the garbage collector next runs (a cycle would keep them).
    def live_steps() -> int:
        return sum(type(o) is HandwrittenStep for o in gc.get_objects())

    gc.collect()
    gc.disable()
    try:
        before = live_steps()
        for spec in (ModelSpec(rows=2), ModelSpec(rows=2, heads="multilabel")):
            labelled = data if spec.heads == "softmax" else _labelled(data)
            train(labelled, spec, TINY, engine="handwritten")
            assert live_steps() == before, spec.heads
    finally:
        gc.enable()


def test_an_unknown_engine_is_refused(data):
    with pytest.raises(ValueError, match="engine must be one of handwritten, autograd"):
        train(data, ModelSpec(rows=2), TINY, engine="jax")


def test_the_compiled_softmax_loss_and_gradient_are_torchs():
    from selfnav.model.handwritten import _softmax_cross_entropy

    g = torch.Generator().manual_seed(5)
    scale = torch.tensor([1.0, 10.0, 40.0]).repeat_interleave(17)[:50, None]
    logits = torch.randn(50, 3, generator=g) * scale  # confident logits too
    logits[0] = torch.tensor([3.0, 3.0, -1.0])  # a tie: the first largest counts
    labels = torch.randint(0, 3, (50,), generator=g)
    leaf = logits.clone().requires_grad_()
    expected = torch.nn.functional.cross_entropy(leaf, labels)
    expected.backward()
    expected = float(expected.detach())
    grad = np.empty((3, 50), np.float32)
    total, right = _softmax_cross_entropy(
        np.ascontiguousarray(logits.numpy().T), labels.numpy(), grad, True
    )
    assert abs(total / 50 - expected) < 1e-6 * max(1.0, expected)
    assert right == int((logits.argmax(1) == labels).sum())
    assert np.allclose(grad.T, leaf.grad.numpy(), rtol=1e-5, atol=1e-8)


def test_the_exponential_and_logarithm_are_libms_within_a_few_float64_ulps():
    import math

    from selfnav.model.handwritten import _exp, _log

    for t in np.linspace(-80.0, 0.0, 2001):
        assert abs(_exp(t) - math.exp(t)) <= 1e-15 * math.exp(t)
    assert _exp(-800.0) == 0.0
    for s in np.linspace(1.0, 3.0, 2001):
        assert abs(_log(s) - math.log(s)) <= 1e-15 * max(1.0, math.log(s))
