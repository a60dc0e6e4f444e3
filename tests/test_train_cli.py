"""``selfnav train`` smoke tests with tiny budgets; the paper profile as a slow test."""

from __future__ import annotations

import json

import numpy as np
import pyarrow as pa
import pytest
from synthetic_records import make_records, write_records

from selfnav import Decision, load_controller
from selfnav.cli import main
from selfnav.model import load_model


@pytest.fixture(scope="module")
def records_dir(tmp_path_factory):
    pytest.importorskip("torch", reason="training needs the train extra")
    table = pa.concat_tables(
        [make_records(90, seed=31), make_records(40, seed=32, source="expert")]
    )
    return write_records(tmp_path_factory.mktemp("records"), table)


def _train(records_dir, out, *args):
    argv = ["train", str(records_dir), "--out", str(out), "--profile", "quick", "--quiet"]
    return main([*argv, "--per-decision", "120", "--epochs", "1", *args])


def test_train_a_biased_2x67_model(records_dir, tmp_path, capsys):
    out = tmp_path / "model"
    assert _train(records_dir, out, "--image", "2x67", "--bias", "30", "--seed", "3") == 0
    printed = capsys.readouterr().out
    assert "N_STRAIGHT" in printed and "trained in" in printed
    meta = json.loads((out / "model.json").read_text())
    assert meta["image"]["type"] == "2x67" and meta["seed"] == 3
    assert meta["training"]["set"]["kind"] == "biased"
    assert meta["training"]["set"]["bias_percent"] == 30.0
    assert meta["training"]["config"]["epochs"] == 1
    assert (out / "curves.csv").exists() and (out / "curves.png").exists()
    c = load_controller(str(out))
    assert isinstance(c.decide([5.0] * 667, 0.0), Decision)


def test_expert_records_give_the_supervised_set(records_dir, tmp_path):
    out = tmp_path / "sup"
    assert _train(records_dir, out, "--image", "1x67", "--source", "expert") == 0
    model = load_model(out)
    assert model.spec.rows == 1
    assert model.metadata["training"]["set"]["kind"] == "supervised"
    assert model.metadata["training"]["set"]["sources"] == ["expert"]


def test_unsupervised_1x67_is_the_collision_avoidance_set(records_dir, tmp_path):
    out = tmp_path / "ca"
    assert _train(records_dir, out, "--image", "1x67", "--downsampling", "min") == 0
    meta = load_model(out).metadata
    assert meta["training"]["set"]["kind"] == "collision-avoidance"
    assert meta["image"]["downsampling"] == "min"


def test_bad_inputs_are_clear(records_dir, tmp_path, capsys):
    assert _train(tmp_path / "missing", tmp_path / "m", "--image", "2x67") == 2
    assert "no such records directory" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        _train(records_dir, tmp_path / "m", "--image", "3x67")
    with pytest.raises(SystemExit):
        _train(records_dir, tmp_path / "m", "--image", "2x67", "--bias", "120")


@pytest.mark.slow
def test_paper_profile_end_to_end(records_dir, tmp_path):
    out = tmp_path / "paper"
    argv = ["train", str(records_dir), "--out", str(out), "--image", "2x67", "--quiet"]
    assert main([*argv, "--per-decision", "600"]) == 0
    meta = load_model(out).metadata["training"]
    assert meta["config"]["learning_rate"] == 1e-4 and meta["config"]["epochs"] == 20
    assert meta["config"]["batch_size"] == 128 and meta["config"]["momentum"] == 0.9


def test_the_handwritten_engine_trains_the_same_network_up_to_rounding(records_dir, tmp_path):
    outs = {e: tmp_path / e for e in ("autograd", "handwritten")}
    for engine, out in outs.items():
        assert _train(records_dir, out, "--image", "2x67", "--engine", engine) == 0
    models = {e: load_model(out) for e, out in outs.items()}
    assert {e: m.metadata["engine"] for e, m in models.items()} == {e: e for e in outs}
    a, h = models["autograd"].tensors, models["handwritten"].tensors
    assert a.keys() == h.keys()
    for name in a:
        assert np.allclose(a[name], h[name], rtol=1e-3, atol=1e-4), name
    # ... and not bit for bit: the flag reached training (the engines round differently).
    assert any(not np.array_equal(a[name], h[name]) for name in a)


def test_an_unknown_engine_is_refused(records_dir, tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_:
        _train(records_dir, tmp_path / "m", "--image", "2x67", "--engine", "fast")
    assert exit_.value.code == 2 and "--engine" in capsys.readouterr().err
    assert not (tmp_path / "m").exists()
