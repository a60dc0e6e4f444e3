"""Ensembles: K multi-label networks in one model whose logits are averaged before the rule."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

pytest.importorskip("torch", reason="training the members needs the train extra")

from labelled_walk import labelled_walk

from selfnav import World
from selfnav.cli import main
from selfnav.controllers.cnn import CNNController
from selfnav.evaluation.protocol import evaluate
from selfnav.model.numpy_net import NumpyCNN
from selfnav.model.spec import MAX_MEMBERS, DecisionRule, ModelError, ModelSpec
from selfnav.model.store import load_model, save_model
from selfnav.model.training import TrainConfig, train_group
from selfnav.selftrain.config import SelfTrainConfig
from selfnav.selftrain.rounds import selftrain

TINY = TrainConfig(
    learning_rate=2e-3, epochs=1, batch_size=64, optimizer="adam", validation_fraction=0.1
)
SPEC = ModelSpec(rows=2, heads="multilabel")
RULE = {"decision_rule": DecisionRule(safe_threshold=0.5).to_dict()}


@pytest.fixture(scope="module")
def scenes():
    """States a random walk visits in the default arena, labelled by branching."""
    data, visits = labelled_walk(World.generate(seed=0), 800)
    return data, visits.ranges, visits.bearings_deg


@pytest.fixture(scope="module")
def ensemble(tmp_path_factory, scenes):
    """Three networks trained side by side (seeds 0, 1, 2), saved as one model."""
    data = scenes[0]
    results = train_group([data] * 3, SPEC, [replace(TINY, seed=s) for s in range(3)])
    spec = replace(SPEC, members=3)
    path = tmp_path_factory.mktemp("ens") / "m"
    save_model(path, spec, spec.join_members([r.tensors for r in results]), RULE)
    return path, [r.tensors for r in results]


def test_the_ensemble_is_the_mean_of_its_members_logits(ensemble, scenes):
    path, members = ensemble
    images = scenes[0].images
    model = load_model(path)
    assert model.spec.members == 3 and model.spec.network().members == 1
    logits = np.stack([NumpyCNN(SPEC, t).logits(images) for t in members])
    mean = (logits.astype(np.float64).sum(axis=0) / 3).astype(np.float32)
    np.testing.assert_array_equal(model.numpy_net().logits(images), mean)
    # Not one member's decisions: averaging changes some picks.
    ens = CNNController(path).decide_images(images)
    for i, tensors in enumerate(members):
        alone = save_model(path.parent / f"member{i}", SPEC, tensors, RULE)
        assert (CNNController(alone).decide_images(images) != ens).any()


def test_an_ensemble_decides_alike_compiled_numpy_torch_and_onnx(ensemble, scenes, tmp_path):
    pytest.importorskip("onnxruntime", reason="the deploy extra")
    path, _ = ensemble
    _, ranges, bearings = scenes
    ranges = ranges.astype(np.float64)
    goals = np.zeros(len(ranges))
    fast = CNNController(path)
    per_scan = [int(fast.decide(r, b)) for r, b in zip(ranges, bearings, strict=True)]
    assert fast.decide_many(ranges, bearings, goals).tolist() == per_scan
    images = np.stack([fast.image(r, b) for r, b in zip(ranges, bearings, strict=True)])
    assert fast.decide_images(images).tolist() == per_scan
    onnx_path = tmp_path / "ens.onnx"
    assert main(["export", str(path), "--onnx", str(onnx_path)]) == 0
    reference = np.asarray(fast._outputs(images))
    for other in (CNNController(path, backend="torch"), CNNController(onnx_path)):
        np.testing.assert_allclose(np.asarray(other._outputs(images)), reference, atol=2e-5)
        assert other.decide_images(images).tolist() == per_scan
    assert len(set(per_scan)) > 1


def test_evaluate_drives_an_ensemble_in_compiled_runs_as_step_by_step(ensemble):
    path, _ = ensemble
    compiled = evaluate(str(path), seeds=1, decisions=150).runs[0].trajectory
    stepped = evaluate(str(path), seeds=1, decisions=150, options={"backend": "torch"})
    np.testing.assert_array_equal(compiled.decisions, stepped.runs[0].trajectory.decisions)


def test_model_json_names_members_only_for_an_ensemble(ensemble, tmp_path):
    path, members = ensemble
    meta = json.loads((path / "model.json").read_text())
    assert meta["image"]["members"] == 3
    assert "members" not in SPEC.to_dict()  # a single network's model.json is as before
    assert ModelSpec.from_dict(meta["image"]) == replace(SPEC, members=3)
    for bad in (0, MAX_MEMBERS + 1, "3", True):
        with pytest.raises(ModelError, match="members"):
            ModelSpec.from_dict({**meta["image"], "members": bad})
    with pytest.raises(ModelError, match="members"):
        ModelSpec(members=0)
    two = replace(SPEC, members=2)
    with pytest.raises(ModelError, match="missing tensors"):
        save_model(tmp_path / "x", two, dict(members[0]))
    with pytest.raises(ModelError, match="needs as many"):
        two.join_members(members)


def test_selftrain_trains_an_ensemble_per_round_whose_first_member_is_the_single_run(tmp_path):
    base = SelfTrainConfig(
        rounds=1, worlds_per_round=2, states_per_world=200, train=TINY, eval_seeds=1,
        eval_decisions=100,
    )  # fmt: skip
    assert "ensemble" not in base.to_dict()  # runs and caches from before keep their config
    with pytest.raises(ValueError, match="ensemble"):
        replace(base, ensemble=0)
    one = selftrain(tmp_path / "one", base)
    two = selftrain(tmp_path / "two", replace(base, rounds=2, ensemble=2))
    assert two["config"]["ensemble"] == 2
    first = load_model(tmp_path / "two" / "rounds" / "round-00")
    assert first.spec.members == 2
    single = load_model(tmp_path / "one" / "rounds" / "round-00").tensors
    for name, value in first.spec.split_members(first.tensors)[0].items():
        np.testing.assert_array_equal(value, single[name])  # member 0: seed 0, as alone
    losses = [m["final_val_loss"] for m in two["rounds"][0]["training"]["members"]]
    assert len(losses) == 2 and losses[0] != losses[1]
    assert two["rounds"][1]["policy"] == "round 0 network"
    assert load_model(tmp_path / "two").spec.members == 2
    assert one["rounds"][0]["states"] == two["rounds"][0]["states"]
    # Two workers train the members in two processes at once: the same model and report.
    apart = selftrain(tmp_path / "apart", replace(base, rounds=2, ensemble=2), workers=2)
    assert apart == two
    for name in ("weights.safetensors", "selftrain.json"):
        assert (tmp_path / "apart" / name).read_bytes() == (tmp_path / "two" / name).read_bytes()


def test_selftrain_cli_ensemble_flag_and_the_profiles_average_three(tmp_path, capsys):
    from selfnav.selftrain.config import profile

    assert profile("full").ensemble == profile("quick").ensemble == 3
    out = tmp_path / "model"
    args = ["selftrain", "--out", str(out), "--rounds", "1", "--worlds", "1", "--states", "300"]
    assert main([*args, "--epochs", "1", "--ensemble", "2", "--quiet"]) == 0
    assert json.loads((out / "selftrain.json").read_text())["config"]["ensemble"] == 2
    assert load_model(out).spec.members == 2
    too_many = ["--out", str(tmp_path / "x"), "--ensemble", str(MAX_MEMBERS + 1), "--quiet"]
    assert main(["selftrain", *too_many]) == 2
    assert "ensemble must be in 1.." in capsys.readouterr().err
    assert not (tmp_path / "x").exists()  # refused before anything was written
