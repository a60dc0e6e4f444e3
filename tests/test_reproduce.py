"""``selfnav reproduce``: every artefact of a tiny run, determinism, resume and incremental reruns.

The module runs the ``smoke`` profile once (every step of both experiments, tiny
budgets) through the CLI; the other tests copy its directory and change one
thing. The full ``quick`` profile, with its 5-minute budget, is a slow test.
"""

from __future__ import annotations

import csv
import json
import math
import shutil

import numpy as np
import pytest
from PIL import Image

from selfnav.cli import main
from selfnav.reproduce import get_profile, reproduce
from selfnav.reproduce.beyond_plan import BeyondBudget
from selfnav.reproduce.paper import PAPER_ROWS
from selfnav.reproduce.plan import BASELINES, plan
from selfnav.reproduce.profiles import parse_setting
from selfnav.reproduce.report import TABLE_FILES
from selfnav.reproduce.results import findings
from selfnav.reproduce.runner import STEP_FILE, Step

FIGURE_COLOURS = {
    # file: an RGB colour its data is drawn in (matplotlib's tab: palette, the box brown)
    "fig2_images.png": (214, 39, 40),  # the scan's rays and hits (tab:red)
    "fig4_training_bias.png": (31, 119, 180),  # direction (tab:blue)
    "fig5_output_bias.png": (255, 127, 14),  # collision avoidance (tab:orange)
    "fig6_trajectories.png": (31, 119, 180),  # seed 0's path (tab:blue)
    "figA1_arena.png": (139, 90, 43),  # boxes
    "figA2_training.png": (31, 119, 180),  # training curve (tab:blue)
}


def _pixels_near(path, rgb, tol=40) -> int:
    img = np.asarray(Image.open(path).convert("RGB"), dtype=int)
    return int((np.abs(img - np.array(rgb)).sum(axis=-1) < tol).sum())


def _rows(results):
    return {r["id"]: r for r in results["rows"]}


def _expected_ids(profile):
    return (
        {"supervised/2x67", "supervised/1x67"}
        | {f"training_bias/{b:g}" for b in profile.biases}
        | {f"output_bias/{x:g}" for x in profile.output_biases}
        | {f"baseline/{b}" for b in BASELINES}
    )


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    pytest.importorskip("torch", reason="training needs the train extra")
    out = tmp_path_factory.mktemp("reproduce") / "smoke"
    assert main(["reproduce", "--profile", "smoke", "--out", str(out), "--quiet"]) == 0
    return out


@pytest.fixture
def copy_of_smoke(smoke, tmp_path):
    out = tmp_path / "run"
    shutil.copytree(smoke, out)
    return out


def test_smoke_run_writes_every_figure_as_a_png_with_data(smoke):
    out = smoke
    for name, colour in FIGURE_COLOURS.items():
        with Image.open(out / name) as img:
            assert img.format == "PNG"
            img.verify()
        with Image.open(out / name) as img:
            grey = np.asarray(img.convert("L"), dtype=float)
        assert grey.std() > 5, f"{name} looks blank"
        assert _pixels_near(out / name, colour) > 50, f"{name}: no data drawn in {colour}"


def test_results_json_has_every_controller_with_finite_headline_figures(smoke):
    out = smoke
    results = json.loads((out / "results.json").read_text())
    profile = get_profile("smoke")
    rows = _rows(results)
    assert set(rows) == _expected_ids(profile)
    controllers = {r["controller"] for r in results["rows"]}
    assert controllers == {"cnn", *BASELINES}
    for row in results["rows"]:
        assert row["runs"] == profile.seeds * profile.train_seeds
        for metric in ("direction", "north_time", "collision_avoidance"):
            assert set(row[metric]) == {"mean", "std"}
            assert math.isfinite(row[metric]["mean"]) and math.isfinite(row[metric]["std"])
    assert rows["training_bias/30"]["settings"]["bias_percent"] == 30.0
    assert rows["output_bias/0.1"]["settings"]["output_bias"] == 0.1
    assert {c["row"] for c in results["paper_comparison"]} == {p.row_id for p in PAPER_ROWS}
    assert all(c["ours"] is not None for c in results["paper_comparison"])
    assert len(results["findings"]) == 4
    assert {f["verdict"] for f in results["findings"]} <= {
        "reproduced",
        "partly",
        "not reproduced",
    }


def test_tables_a3_and_a4_have_every_row(smoke):
    out = smoke
    profile = get_profile("smoke")
    with (out / TABLE_FILES["A3"]).open() as f:
        a3 = list(csv.DictReader(f))
    with (out / TABLE_FILES["A4"]).open() as f:
        a4 = list(csv.DictReader(f))
    refs = [f"baseline/{b}" for b in BASELINES]
    assert [r["row"] for r in a3] == [
        *(f"training_bias/{b:g}" for b in profile.biases),
        "supervised/2x67",
        *refs,
    ]
    assert [r["row"] for r in a4] == [
        *(f"output_bias/{x:g}" for x in profile.output_biases),
        "supervised/1x67",
        *refs,
    ]
    by_id = {r["row"]: r for r in a3}
    assert float(by_id["training_bias/30"]["paper_direction"]) == pytest.approx(0.766)
    assert float(by_id["training_bias/30"]["direction_std"]) >= 0


def test_report_sets_the_paper_beside_ours_and_says_what_reproduces(smoke):
    out = smoke
    md = (out / "report.md").read_text()
    for p in PAPER_ROWS:
        assert p.label in md
        assert p.direction_text() in md
    for verdict_line in ("0 % training bias already heads", "30 % is the best training bias"):
        assert verdict_line in md
    page = (out / "report.html").read_text()
    # Every figure inline, and the generalisation table's (suite.png).
    assert page.count("data:image/png;base64,") == len(FIGURE_COLOURS) + 1
    assert "<table>" in page


def test_same_profile_same_seeds_gives_the_same_numbers(smoke, tmp_path):
    # A fresh run with one worker and a shorter sweep: the rows both runs have
    # must agree exactly (results do not depend on workers or on the sweep).
    profile = get_profile("smoke", biases=(0.0, 30.0), output_biases=(0.0, 0.1))
    outcome = reproduce(profile, tmp_path / "again", workers=1)
    ours = _rows(outcome.results)
    theirs = _rows(json.loads((smoke / "results.json").read_text()))
    assert set(ours) < set(theirs)
    for row_id, row in ours.items():
        assert row == theirs[row_id], row_id


def test_a_second_run_reuses_every_step_and_rewrites_the_same_results(copy_of_smoke):
    before = (copy_of_smoke / "results.json").read_text()
    outcome = reproduce(get_profile("smoke"), copy_of_smoke, workers=2)
    assert outcome.stats.ran == []
    assert len(outcome.stats.reused) == len(plan(get_profile("smoke")).steps())
    assert (copy_of_smoke / "results.json").read_text() == before
    log = (copy_of_smoke / "steps.log").read_text().splitlines()
    assert sum(" reused " in line for line in log) == len(outcome.stats.reused)


def test_more_seeds_runs_only_the_new_evaluations(copy_of_smoke):
    outcome = reproduce(get_profile("smoke", seeds=2), copy_of_smoke, workers=2)
    assert {s.kind for s in outcome.stats.ran} == {"evaluate"}
    assert {s.config["seed"] for s in outcome.stats.ran} == {1}
    assert len(outcome.stats.ran) == len(_expected_ids(get_profile("smoke")))
    assert all(r["runs"] == 2 for r in outcome.results["rows"])


def test_changing_the_expert_data_reruns_only_the_supervised_networks(copy_of_smoke):
    profile = get_profile("smoke", expert_good=3_000)
    outcome = reproduce(profile, copy_of_smoke, workers=1)
    ran = sorted((s.kind, s.name) for s in outcome.stats.ran)
    assert [k for k, _ in ran].count("collect") == 1
    assert all("expert" in n for k, n in ran if k == "collect")
    trained = [n for k, n in ran if k == "train"]
    assert sorted(trained) == ["train supervised 1x67 seed 0", "train supervised 2x67 seed 0"]
    evaluated = [n for k, n in ran if k == "evaluate"]
    assert sorted(evaluated) == [
        "evaluate supervised, 1x67 seed 0",
        "evaluate supervised, 2x67 seed 0",
    ]


def test_a_killed_step_is_rerun_and_its_leftovers_discarded(copy_of_smoke):
    profile = get_profile("smoke")
    the_plan = plan(profile)
    step = the_plan.row("training_bias/30").evaluations[0]
    final = copy_of_smoke / "cache" / step.kind / step.key
    shutil.rmtree(final)
    half = final.with_name(".tmp-" + step.key)
    half.mkdir()
    (half / "run.json").write_text("{")  # a half-written file from a killed run
    outcome = reproduce(profile, copy_of_smoke, workers=1)
    assert [s.key for s in outcome.stats.ran] == [step.key]
    assert (final / STEP_FILE).is_file() and not half.exists()


def test_a_killed_collection_resumes_from_its_written_shards(copy_of_smoke):
    profile = get_profile("smoke")
    step = plan(profile).data["unsupervised"]
    final = copy_of_smoke / "cache" / step.kind / step.key
    half = final.with_name(".tmp-" + step.key)
    final.rename(half)  # as if killed after its shards, before publishing
    (half / STEP_FILE).unlink()
    shards = sorted(half.glob("part-*.parquet"))
    assert len(shards) == 2
    shards[-1].unlink()
    before = (copy_of_smoke / "results.json").read_text()
    outcome = reproduce(profile, copy_of_smoke, workers=1)
    assert [s.key for s in outcome.stats.ran] == [step.key]
    info = json.loads((final / STEP_FILE).read_text())
    assert info["summary"]["resumed_chunks"] == 1
    assert (copy_of_smoke / "results.json").read_text() == before


def test_step_keys_follow_configuration_and_inputs():
    a = Step("collect", "a", {"good": 10})
    b = Step("train", "b", {"bias": 30.0}, (a,))
    assert Step("collect", "renamed", {"good": 10}).key == a.key
    assert Step("train", "b", {"bias": 30.0}, (Step("collect", "a", {"good": 11}),)).key != b.key
    assert Step("train", "b", {"bias": 40.0}, (a,)).key != b.key


def test_set_parses_profile_fields():
    assert parse_setting("decisions=500") == ("decisions", 500)
    assert parse_setting("biases=0,30") == ("biases", (0.0, 30.0))
    assert parse_setting("learning-rate=0.01") == ("learning_rate", 0.01)
    with pytest.raises(ValueError, match="FIELD=VALUE"):
        parse_setting("nonsense=1")
    with pytest.raises(ValueError, match="profile seeds"):
        get_profile("smoke", seeds=0)


def _row(direction, collision):
    return {
        "direction": {"mean": direction, "std": 0.0},
        "collision_avoidance": {"mean": collision, "std": 0.0},
    }


def test_findings_are_computed_from_the_numbers():
    biases = [0, 10, 20, 30, 40]
    paperlike = {
        "training_bias/0": _row(0.50, 0.97),
        "training_bias/10": _row(0.60, 0.96),
        "training_bias/20": _row(0.70, 0.95),
        "training_bias/30": _row(0.766, 0.942),
        "training_bias/40": _row(0.77, 0.90),
        "output_bias/0": _row(0.05, 0.99),
        "output_bias/0.1": _row(0.764, 0.977),
        "baseline/random": _row(0.0, 0.8),
        "supervised/2x67": _row(0.843, 0.99),
    }
    verdicts = {f["finding"]: f["verdict"] for f in findings(paperlike, biases)}
    assert set(verdicts.values()) == {"reproduced"}
    contrary = dict(paperlike)
    contrary["training_bias/0"] = _row(0.02, 0.97)
    contrary["output_bias/0.1"] = _row(0.764, 0.90)
    contrary["supervised/2x67"] = _row(0.5, 0.9)
    contrary["training_bias/10"] = _row(0.77, 0.9)
    verdicts = {f["finding"]: f["verdict"] for f in findings(contrary, biases)}
    assert verdicts == {
        "zero_bias_heads_to_goal": "not reproduced",
        "best_training_bias_30": "not reproduced",
        "output_bias_fewer_collisions": "not reproduced",
        "supervised_beats_both": "not reproduced",
    }


@pytest.mark.slow
def test_quick_profile_runs_every_step_and_writes_every_artefact(tmp_path):
    # Its time (<= 5 minutes on the 2-core machine) is measured by
    # benchmarks/bench_reproduce.py and recorded in BENCHMARKS.md, not asserted here.
    outcome = reproduce(get_profile("quick"), tmp_path / "quick", workers=2)
    assert set(_rows(outcome.results)) == _expected_ids(get_profile("quick"))
    for name in FIGURE_COLOURS:
        assert (tmp_path / "quick" / name).stat().st_size > 10_000


#: A "Beyond the paper" section small enough for the test suite.
TINY_BEYOND = BeyondBudget(
    selftrain="quick",
    selftrain_overrides={
        "rounds": 2,
        "worlds_per_round": 1,
        "states_per_world": 300,
        "eval_seeds": 1,
        "eval_decisions": 50,
    },
    rl_steps=64,
    seeds=1,
    decisions=40,
    unseen_arenas=0,
    kinds=("maze",),
)


def test_beyond_the_paper_section_runs_after_the_paper_and_is_timed_on_its_own(copy_of_smoke):
    pytest.importorskip("stable_baselines3", reason="the RL rows need the rl extra")
    from selfnav.envs.rl import rl_task

    before = (copy_of_smoke / "results.json").read_bytes()
    run = lambda: reproduce(  # noqa: E731
        get_profile("smoke"), copy_of_smoke, workers=2, beyond=TINY_BEYOND, tasks={"rl": rl_task}
    )
    outcome = run()
    assert not outcome.stats.ran  # the paper's steps are all reused ...
    assert (copy_of_smoke / "results.json").read_bytes() == before  # ... and its results kept
    kinds = {s.kind for s in outcome.beyond.ran}
    assert kinds == {"selftrain", "rl", "beyond-evaluate", "suite"}
    beyond = json.loads((copy_of_smoke / "beyond.json").read_text())
    assert beyond["groups"] == ["training", "maze"]
    ids = [r["id"] for r in beyond["rows"]]
    assert ids == [
        "training_bias/30",
        "output_bias/0.15",
        "selftrain/round-0",
        "selftrain/round-1",
        "selftrain/shield",
        "rl/ppo",
        "rl/dqn",
        "baseline/vfh",
        "baseline/potential-field",
        "baseline/expert",
    ]
    for row in beyond["rows"]:
        for group in beyond["groups"]:
            figures = row["worlds"][group]
            assert figures["runs"] == 1 and figures["total_decisions"] == 40
            assert -1 <= figures["direction"]["mean"] <= 1
    assert len(beyond["checks"]) == 4
    assert (copy_of_smoke / "beyond_rounds.png").stat().st_size > 10_000
    report = (copy_of_smoke / "report.md").read_text()
    assert "## Beyond the paper: a controller that trains itself" in report
    assert "| self-trained + shield |" in report and "| PPO |" in report
    assert "Beyond the paper, timed on its own: 24 steps ran" in report
    # The self-trained network in the generalisation table, every cell of the paper's.
    table = json.loads((copy_of_smoke / "beyond-suite.json").read_text())
    paper_table = json.loads((copy_of_smoke / "suite.json").read_text())
    assert {r["controller"] for r in table["rows"]} == {"self-trained"}
    cells = {(r["world"], r["realism"], r["motion"]) for r in table["rows"]}
    assert cells == {(r["world"], r["realism"], r["motion"]) for r in paper_table["rows"]}
    assert "### The self-trained network in the generalisation table" in report
    assert (copy_of_smoke / "beyond-suite.png").stat().st_size > 10_000
    timings = json.loads((copy_of_smoke / "timings.json").read_text())
    assert timings["beyond_seconds"] > 0 and timings["paper_seconds"] > 0
    first = (copy_of_smoke / "beyond.json").read_bytes()
    again = run()  # every step reused, the same figures
    assert not again.beyond.ran
    assert {s.key for s in outcome.beyond.ran} <= {s.key for s in again.beyond.reused}
    assert (copy_of_smoke / "beyond.json").read_bytes() == first


def test_the_smoke_profile_has_no_beyond_section(smoke):
    assert not (smoke / "beyond.json").exists()
    assert "Beyond the paper" not in (smoke / "report.md").read_text()


def test_a_bad_setting_is_one_line_of_error(tmp_path, capsys):
    argv = ["reproduce", "--profile", "smoke", "--out", str(tmp_path), "--set", "nonsense=1"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "--set expects FIELD=VALUE" in err and "Traceback" not in err


def test_the_report_has_the_generalisation_table_beside_results_json(smoke):
    suite = json.loads((smoke / "suite.json").read_text())
    worlds = {r["world"] for r in suite["rows"]}
    assert worlds == {"arena", "map"} and {r["motion"] for r in suite["rows"]} == {
        "static",
        "moving",
    }
    controllers = {r["controller"] for r in suite["rows"]}
    assert {"expert", "vfh", "potential-field", "greedy"} < controllers
    assert any(c.startswith("train supervised 2x67") for c in controllers)  # a network of the run
    report = (smoke / "report.md").read_text()
    assert "## Generalisation: world kinds, realism, moving obstacles" in report
    assert "suite" not in (smoke / "results.json").read_text()
    assert (smoke / "suite.png").stat().st_size > 1000 and (smoke / "suite.csv").exists()


def test_beyond_plans_never_train_on_an_evaluation_world():
    from selfnav.reproduce.beyond_plan import BUDGETS, beyond_plan
    from selfnav.selftrain.config import profile as selftrain_profile
    from selfnav.sim.layouts import KINDS

    assert set(BUDGETS) == {"quick", "paper"}  # the test suite's smoke profile has none
    for name, budget in BUDGETS.items():
        prof = get_profile(name)
        bplan = beyond_plan(prof, plan(prof), budget, with_rl=True)
        evaluated = {
            (e.config["kind"], e.config["world_seed"]) for r in bplan.rows for e in r.evaluations
        }
        assert {k for k, _ in evaluated} == set(KINDS)
        config = selftrain_profile(budget.selftrain, **budget.selftrain_overrides)
        trained = {
            config.world_of(k, w)
            for k in range(config.rounds)
            for w in range(config.worlds_per_round)
        }
        assert not trained & evaluated
        assert {r.id for r in bplan.rows} >= {
            "selftrain/shield",
            "rl/ppo",
            "rl/dqn",
            "baseline/expert",
        }
        assert all(len(r.evaluations) == len(bplan.rows[0].evaluations) for r in bplan.rows)


def test_networks_train_by_the_handwritten_engine_which_is_in_their_keys():
    from selfnav.reproduce.step_kinds import train_batch_key

    steps = [s for s in plan(get_profile("smoke")).steps() if s.kind == "train"]
    assert steps and {s.config["engine"] for s in steps} == {"handwritten"}
    step = steps[0]
    other = Step(step.kind, step.name, {**step.config, "engine": "autograd"}, step.deps)
    assert other.key != step.key
    assert train_batch_key(other.config) != train_batch_key(step.config)
