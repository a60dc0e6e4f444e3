"""``selfnav evaluate`` smoke tests with tiny budgets: files, figures, determinism, errors."""

from __future__ import annotations

import json

import numpy as np
import pytest
from synthetic_records import make_records

from selfnav.cli import main
from selfnav.data.training_sets import build_training_set
from selfnav.evaluation.protocol import evaluate
from selfnav.model import ModelSpec
from selfnav.model.training import TrainConfig, train_and_save


def _evaluate(tmp_path, *args):
    out = tmp_path / "eval"
    assert main(["evaluate", *args, "--out", str(out), "--quiet", "--workers", "1"]) == 0
    return json.loads((out / "metrics.json").read_text()), out


def test_evaluate_writes_metrics_table_and_figure(tmp_path, capsys):
    metrics, out = _evaluate(tmp_path, "vfh", "--decisions", "150", "--seeds", "2")
    for key in ("direction", "north_time", "collision_avoidance"):
        assert set(metrics[key]) == {"mean", "std"}
        assert 0.0 <= metrics[key]["mean"] <= 1.0
    assert metrics["decisions"] == 150 and metrics["seeds"] == [0, 1]
    assert len(metrics["per_seed"]) == 2
    assert {"goal_arrivals", "resets", "collisions"} <= set(metrics)
    assert {"goal_arrivals", "resets"} <= set(metrics["per_seed"][0])
    assert (out / "trajectories.png").stat().st_size > 1000
    assert (out / "trajectories.npz").exists()
    table = capsys.readouterr().out
    assert "direction" in table and "collision avoid." in table


def test_evaluate_is_deterministic_and_unseen_worlds_are_reported(tmp_path):
    a, _ = _evaluate(tmp_path / "a", "random", "--decisions", "100", "--seeds", "2")
    b, _ = _evaluate(tmp_path / "b", "random", "--decisions", "100", "--seeds", "2")
    assert a["per_seed"] == [
        dict(r, seconds=s["seconds"]) for r, s in zip(b["per_seed"], a["per_seed"], strict=True)
    ]
    c, _ = _evaluate(
        tmp_path / "c", "greedy", "--decisions", "80", "--seeds", "1", "--unseen-worlds", "1"
    )
    unseen = c["unseen_worlds"]
    assert len(unseen["worlds"]) == 1 and unseen["worlds"][0]["world_id"] != c["world_id"]
    assert 0 <= unseen["collision_avoidance"]["mean"] <= 1


def test_worker_processes_give_the_same_numbers():
    one = evaluate("random", seeds=2, decisions=60, workers=1).report()
    two = evaluate("random", seeds=2, decisions=60, workers=2).report()
    strip = lambda r: [{k: v for k, v in s.items() if k != "seconds"} for s in r["per_seed"]]  # noqa: E731
    assert strip(one) == strip(two)


def test_evaluate_a_model_with_output_bias(tmp_path):
    pytest.importorskip("torch", reason="training needs the train extra")
    data = build_training_set(make_records(60, seed=5), rows=1, per_decision=80)
    model = train_and_save(
        data, ModelSpec(rows=1), tmp_path / "m", TrainConfig(epochs=1, batch_size=16, threads=1)
    )
    metrics, _ = _evaluate(
        tmp_path, str(model), "--output-bias", "0.1", "--decisions", "60", "--seeds", "1"
    )
    assert metrics["options"] == {"output_bias": 0.1}
    assert metrics["controller"] == str(model)


def test_unknown_controller_is_one_clear_line(tmp_path, capsys):
    assert main(["evaluate", "warp-drive", "--out", str(tmp_path), "--decisions", "5"]) == 2
    err = capsys.readouterr().err
    assert "unknown controller 'warp-drive'" in err and "vfh" in err
    assert "Traceback" not in err


def test_bad_numbers_are_refused(tmp_path):
    with pytest.raises(SystemExit):
        main(["evaluate", "vfh", "--out", str(tmp_path), "--decisions", "0"])
    assert main(["evaluate", "vfh", "--out", str(tmp_path), "--output-bias", "-1"]) == 2


def test_initial_starts_layouts_and_standard_metrics():
    e = evaluate("vfh", seeds=1, decisions=400, start="initial", layouts=["walls"])
    report = e.report()
    assert report["start"] == "initial"
    run = e.runs[0].trajectory
    first = run.starts[0]
    # Every episode after a reset begins where the run began.
    for i in np.flatnonzero(run.resets[:-1]):
        np.testing.assert_array_equal(run.starts[i + 1], first)
    assert report["unseen_worlds"]["worlds"][0]["layout"] == "walls"
    for key in ("success_rate", "spl", "collisions_per_km"):
        assert key in report and key in report["per_seed"][0]
    assert "success" in e.table() and "walls" in e.table()
    # Each world's direction bound: what shortest traverses from its starts score.
    walls = report["unseen_worlds"]["worlds"][0]
    assert 0.9 < report["direction_bound"] <= 1.0 and 0.9 < walls["direction_bound"] <= 1.0
    ratio = report["direction"]["mean"] / report["direction_bound"]
    assert report["direction_of_bound"] == pytest.approx(ratio)
    assert "dir. bound" in e.table()


def test_turned_world_puts_the_goal_east():
    from selfnav.sim.arena_variants import turn_to_goal
    from selfnav.sim.world import World

    w = World.generate(seed=0)
    east = turn_to_goal(w, 90)
    assert (east.width, east.length) == (w.length, w.width)
    assert east.start_zones[0].x == pytest.approx(w.start_zones[0].y)
    # Four quarter turns are the identity; other angles are refused.
    assert turn_to_goal(turn_to_goal(east, 180), 90).world_id == w.world_id
    with pytest.raises(ValueError, match="quarter turns"):
        turn_to_goal(w, 45)
