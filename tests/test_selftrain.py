"""Multi-label heads, the decision rule, and ``selfnav selftrain`` end to end on tiny budgets."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

pytest.importorskip("torch", reason="self-training trains networks: the train extra")

from labelled_walk import labelled_walk

from selfnav import World, load_controller
from selfnav.cli import main
from selfnav.controllers.cnn import CNNController
from selfnav.data.images import scan_to_image
from selfnav.data.training_sets import regret
from selfnav.model.spec import DecisionRule, ModelError, ModelSpec
from selfnav.model.store import load_model, save_model
from selfnav.model.training import TrainConfig, train
from selfnav.selftrain.config import SelfTrainConfig, profile
from selfnav.selftrain.driving import drive
from selfnav.selftrain.rounds import selftrain

TINY_TRAIN = TrainConfig(
    learning_rate=2e-3, epochs=1, batch_size=64, optimizer="adam", validation_fraction=0.1
)


def _tiny(**fields) -> SelfTrainConfig:
    base = SelfTrainConfig(
        rounds=2,
        worlds_per_round=2,
        states_per_world=300,
        train=TINY_TRAIN,
        eval_seeds=1,
        eval_decisions=200,
    )
    return replace(base, **fields)


@pytest.fixture(scope="module")
def labelled():
    return labelled_walk(World.generate(seed=7), 3000)[0]


@pytest.fixture(scope="module")
def multilabel_model(tmp_path_factory, labelled):
    spec = ModelSpec(rows=2, heads="multilabel")
    result = train(labelled, spec, replace(TINY_TRAIN, epochs=3))
    rule = DecisionRule(safe_threshold=0.5)
    return save_model(
        tmp_path_factory.mktemp("ml") / "m", spec, result.tensors, {"decision_rule": rule.to_dict()}
    )


def test_regret_is_zero_for_the_best_safe_move_and_nan_where_unsafe():
    r = regret(np.array([[1.0, np.nan, 0.5], [np.nan] * 3]))
    np.testing.assert_allclose(r[0], [0.0, np.nan, -0.5])
    assert np.isnan(r[1]).all()


def test_decision_rule_takes_the_safest_move_that_makes_progress():
    rule = DecisionRule(safe_threshold=0.9, progress_margin_m=0.05, safety_margin=0.05)
    outputs = np.array(
        [
            [0.99, 0.95, 0.99, 0.0, -0.5, -0.1],  # straight: safe and best
            [0.50, 0.95, 0.99, 0.0, -0.5, -0.1],  # straight unsure: best of the others
            [0.91, 0.99, 0.2, 0.0, -0.03, 0.0],  # a near-tie that is much safer wins
            [0.2, 0.3, 0.1, 0.0, 0.0, 0.0],  # nothing safe enough: the safest
        ]
    )
    assert rule.choose(outputs).tolist() == [0, 2, 1, 1]
    # A veto rules moves out; bias factors scale safety.
    assert rule.choose(outputs[:1], allowed=np.array([[False, True, True]])).tolist() == [2]
    # Nothing near safe: numpy's sigmoid gives some 1e-19 where onnxruntime's gives 0;
    # below the floor both count as equal and the most progress wins, in both forms
    # and in the compiled rule.
    hopeless = np.array([[2e-19, 1e-20, 3e-19, -0.3, 0.2, -0.1], [0, 0, 0, -0.3, 0.2, -0.1]])
    assert rule.choose(hopeless).tolist() == [1, 1]
    from selfnav.model.fused import _MULTILABEL, _choose

    logits = np.array([-43.0, -46.0, -42.5, -0.3, 0.2, -0.1])
    thresholds = np.array([rule.safe_threshold, rule.progress_margin_m, rule.safety_margin])
    ones, free = np.ones(3), np.ones(3, dtype=np.bool_)
    assert _choose(logits, _MULTILABEL, ones, False, free, thresholds, np.empty(9)) == 1
    with pytest.raises(ModelError, match="safe_threshold"):
        DecisionRule(safe_threshold=2.0)


def test_multilabel_model_gives_the_same_decisions_in_numpy_torch_and_onnx(
    tmp_path, multilabel_model, labelled
):
    onnx_path = tmp_path / "m.onnx"
    assert main(["export", str(multilabel_model), "--onnx", str(onnx_path)]) == 0
    images = labelled.images[:500]
    outs, decisions = {}, {}
    for backend, where in (("numpy", multilabel_model), ("torch", multilabel_model)):
        c = CNNController(where, backend=backend)
        outs[backend] = np.asarray(c._outputs(images))
        decisions[backend] = c.decide_images(images)
    onnx = CNNController(onnx_path)
    assert onnx.backend == "onnx" and onnx.decision_rule == DecisionRule(safe_threshold=0.5)
    outs["onnx"], decisions["onnx"] = np.asarray(onnx._outputs(images)), onnx.decide_images(images)
    for other in ("torch", "onnx"):
        np.testing.assert_allclose(outs[other], outs["numpy"], atol=2e-5)
        np.testing.assert_array_equal(decisions[other], decisions["numpy"])
    assert outs["numpy"].shape == (500, 6)
    assert len(set(decisions["numpy"].tolist())) > 1


def test_old_softmax_model_json_without_heads_still_loads(multilabel_model, tmp_path):
    meta = json.loads((multilabel_model / "model.json").read_text())
    assert meta["image"]["heads"] == "multilabel"
    del meta["image"]["heads"]
    assert ModelSpec.from_dict(meta["image"]).heads == "softmax"


def test_selftrain_cli_writes_a_loadable_exportable_model(tmp_path, capsys):
    out = tmp_path / "model"
    args = ["selftrain", "--out", str(out), "--rounds", "2", "--worlds", "2", "--states", "300"]
    assert main([*args, "--epochs", "1", "--quiet"]) == 0
    report = json.loads((out / "selftrain.json").read_text())
    assert [r["round"] for r in report["rounds"]] == [0, 1]
    first = report["rounds"][0]
    assert first["states"] == 600 and first["policy"] == "random walk"
    assert report["rounds"][1]["training_states"] == 1200
    for key in ("success_rate", "direction", "collision_avoidance", "spl"):
        assert key in first["evaluation"]
    assert first["curve"][0]["epoch"] == 1
    best = report["final_round"]  # the model kept is the round best on the validation world
    assert report["final"] == report["rounds"][best]["evaluation"]
    chosen = out / "rounds" / f"round-{best:02d}" / "weights.safetensors"
    assert (out / "weights.safetensors").read_bytes() == chosen.read_bytes()
    assert (out / "rounds.png").stat().st_size > 1000
    timings = json.loads((out / "timings.json").read_text())  # wall and CPU, per phase
    for phase in ("round 0 data", "round 1 training", "round 1 evaluation"):
        assert timings[f"{phase} s"] >= 0 and timings[f"{phase} cpu s"] > 0
    assert timings["total cpu s (this invocation)"] > 0
    assert load_model(out).spec.heads == "multilabel"
    assert load_controller(str(out)).decide(np.full(667, np.inf), 0.0) is not None
    assert main(["export", str(out), "--onnx", str(tmp_path / "m.onnx")]) == 0
    # The run is in place: a second start without --resume is refused in one line.
    assert main(args) == 2
    assert "--resume" in capsys.readouterr().err


def test_same_seed_same_model_and_report_with_one_or_two_workers_and_after_resume(tmp_path):
    config = _tiny()
    one = selftrain(tmp_path / "one", config, workers=1)
    two = selftrain(tmp_path / "two", config, workers=2)
    assert one == two
    for name in ("weights.safetensors", "selftrain.json"):
        assert (tmp_path / "one" / name).read_bytes() == (tmp_path / "two" / name).read_bytes()
    # Interrupt: lose the last round and one of its shards, then resume.
    import shutil

    shutil.rmtree(tmp_path / "two" / "rounds" / "round-01")
    (tmp_path / "two" / "data" / "round-01" / "part-0001.parquet").unlink()
    again = selftrain(tmp_path / "two", config, workers=1, resume=True)
    assert again == one
    a = (tmp_path / "one" / "weights.safetensors").read_bytes()
    assert (tmp_path / "two" / "weights.safetensors").read_bytes() == a
    other = selftrain(tmp_path / "seed1", config.with_seed(1), workers=1)
    assert other["rounds"][0]["labels"] != one["rounds"][0]["labels"]


def test_resume_with_another_config_and_bad_options_are_refused(tmp_path):
    selftrain(tmp_path / "a", _tiny(rounds=1), workers=1)
    with pytest.raises(ValueError, match="another selftrain config"):
        selftrain(tmp_path / "a", _tiny(rounds=1, horizon=3), resume=True)
    with pytest.raises(ValueError, match="unknown selftrain profile"):
        profile("huge")
    with pytest.raises(ValueError, match="layouts"):
        _tiny(layouts=("mars",))
    with pytest.raises(ValueError, match="backend"):
        selftrain(tmp_path / "b", _tiny(), backend="slurm")


def test_the_profiles_drive_more_often_in_the_hard_built_kinds():
    from selfnav.sim.layouts import KINDS

    for name in ("quick", "full"):
        config = profile(name)
        worlds = [config.world_of(0, w) for w in range(config.worlds_per_round)]
        kinds = [kind for kind, _ in worlds]
        assert set(kinds) == set(KINDS) and len({seed for _, seed in worlds}) == len(worlds)
        assert kinds.count("office") == kinds.count("maze") == 3
        assert kinds.count("corridors") == 2 and kinds.count("arena") == 1


def test_the_round_kept_is_the_best_on_the_validation_world():
    from selfnav.selftrain.rounds import best_round

    def r(success, avoidance, direction):
        figures = {
            "success_rate": success,
            "collision_avoidance": avoidance,
            "direction": direction,
        }
        return {"evaluation": {k: {"mean": v, "std": 0.0} for k, v in figures.items()}}

    assert best_round([r(0.9, 0.99, 0.9), r(1.0, 1.0, 0.96), r(0.94, 0.9996, 0.963)]) == 1
    assert best_round([r(1.0, 1.0, 0.95), r(1.0, 1.0, 0.95)]) == 1  # a tie: the later round
    assert best_round([r(None, 1.0, 0.5), r(0.5, 0.9, 0.4)]) == 1  # no finished traverse: 0


def test_driving_shows_the_policy_the_images_its_model_reads():
    world = World.generate(seed=7)
    seen = []

    def policy(images):
        seen.append(images.copy())
        return np.ones(len(images), dtype=np.int8)

    visits = drive(world, policy, 64, np.random.default_rng(0), downsampling="min", epsilon=0.0)
    want = scan_to_image(visits.ranges, visits.bearings_deg, 0.0, rows=2, downsampling="min")
    assert np.array_equal(np.concatenate(seen), want)
    assert not np.array_equal(want, scan_to_image(visits.ranges, visits.bearings_deg, 0.0))
    with pytest.raises(ValueError, match="downsampling"):
        _tiny(downsampling="max")


def test_a_min_downsampling_run_trains_and_keeps_a_min_model(tmp_path):
    selftrain(tmp_path / "m", _tiny(rounds=1, downsampling="min"), workers=1)
    assert load_model(tmp_path / "m").spec.downsampling == "min"
    assert CNNController(tmp_path / "m").spec.downsampling == "min"


def test_a_deeper_safety_horizon_labels_fewer_moves_safe_on_the_same_states(tmp_path, capsys):
    from selfnav.data import records

    base = ["selftrain", "--rounds", "1", "--worlds", "1", "--states", "300", "--epochs", "1"]
    shallow, deep = tmp_path / "h3", tmp_path / "h3s9"
    assert main([*base, "--out", str(shallow), "--horizon", "3", "--quiet"]) == 0
    assert main([*base, "--out", str(deep), "--horizon", "3", "--safety-horizon", "9"]) == 0
    assert "safety_horizon" not in json.loads((shallow / "selftrain.json").read_text())["config"]
    assert json.loads((deep / "selftrain.json").read_text())["config"]["safety_horizon"] == 9
    a = records.read_records(shallow / "data" / "round-00")
    b = records.read_records(deep / "data" / "round-00")
    assert a.column("x").equals(b.column("x"))  # the same random walk
    safe_a, safe_b = (np.array(t.column("safe").to_pylist()) for t in (a, b))
    assert not (safe_b & ~safe_a).any()
    assert set(b.column("horizon").to_pylist()) == {9}
    capsys.readouterr()
    assert (
        main([*base, "--out", str(tmp_path / "bad"), "--horizon", "5", "--safety-horizon", "4"])
        == 2
    )
    assert "safety_horizon must be in 5.." in capsys.readouterr().err


def test_realism_reads_noisy_images_at_the_same_states_with_the_same_exact_labels_any_workers(
    tmp_path, capsys
):
    from selfnav.data import records
    from selfnav.selftrain.rounds import training_realism
    from selfnav.sim.realism import Realism

    base = ["selftrain", "--rounds", "1", "--worlds", "2", "--states", "300", "--epochs", "1"]
    clean, real = tmp_path / "none", tmp_path / "real"
    assert main([*base, "--out", str(clean), "--quiet"]) == 0
    assert main([*base, "--out", str(real), "--realism", "none,harsh", "--quiet"]) == 0
    assert "realism" not in json.loads((clean / "selftrain.json").read_text())["config"]
    assert json.loads((real / "selftrain.json").read_text())["config"]["realism"] == [
        "none",
        "harsh",
    ]
    two = tmp_path / "real2"
    assert (
        main([*base, "--out", str(two), "--realism", "none,harsh", "--workers", "2", "--quiet"])
        == 0
    )
    for name in ("selftrain.json", "weights.safetensors"):
        assert (two / name).read_bytes() == (real / name).read_bytes()
    a = records.read_records(clean / "data" / "round-00")
    b = records.read_records(real / "data" / "round-00")
    assert a.column("x").equals(b.column("x")) and a.column("safe").equals(b.column("safe"))
    # Shard w is world w: world 0 read with perfect sensors, world 1 with harsh ones.
    (_, clean0), (_, clean1) = records.iter_shards(clean / "data" / "round-00")
    (_, real0), (_, real1) = records.iter_shards(real / "data" / "round-00")
    assert real0.column("ranges").equals(clean0.column("ranges"))
    noisy, exact = (np.array(t.column("ranges").to_pylist()) for t in (real1, clean1))
    assert np.isnan(noisy).any() and not np.isnan(exact).any()
    assert not real1.column("bearing_deg").equals(clean1.column("bearing_deg"))
    # Spurious short returns are left out: the true world's labels would teach ignoring them.
    harsh, taught = Realism.profile("harsh"), training_realism("harsh")
    assert taught.lidar.spurious_prob == 0 < harsh.lidar.spurious_prob
    assert replace(taught.lidar, spurious_prob=harsh.lidar.spurious_prob) == harsh.lidar
    assert (taught.compass, taught.motion) == (harsh.compass, harsh.motion)
    capsys.readouterr()
    assert main([*base, "--out", str(tmp_path / "bad"), "--realism", "foggy"]) == 2
    assert "realism: need one or more of none, urg04lx, harsh" in capsys.readouterr().err
    assert not (tmp_path / "bad").exists()


def test_driving_records_the_move_each_state_was_arrived_by():
    from selfnav.sim.kinematics import RobotConfig

    visits = drive(World.generate(seed=7), None, 400, np.random.default_rng(0), max_episode=20)
    moves = RobotConfig().move_table()
    for robot_episode in np.unique(visits.episodes):
        rows = np.flatnonzero(visits.episodes == robot_episode)
        assert np.array_equal(visits.motion[rows[0]], [0.0, 0.0])
        assert np.array_equal(visits.motion[rows[1:]], moves[visits.decisions[rows[:-1]]])
