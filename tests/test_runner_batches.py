"""Batched steps in the reproduction runner: several steps of a kind in one call, each
still its own cached, verified step with the output it would have alone."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from selfnav.reproduce.runner import STEP_FILE, Runner, Step


def _square(config: dict, inputs: list[Path], out: Path, context: dict) -> dict:
    (out / "value.txt").write_text(str(config["x"] ** 2))
    return {"x": config["x"], "batch": 1}


def _square_batch(configs, inputs, outs, context) -> list[dict]:
    for config, out in zip(configs, outs, strict=True):
        (out / "value.txt").write_text(str(config["x"] ** 2))
    return [{"x": c["x"], "batch": len(configs)} for c in configs]


def _by_parity(config: dict) -> str | None:
    return None if config["x"] < 0 else str(config["x"] % 2)


TASKS = {"square": _square}
BATCHES = {"square": (_square_batch, _by_parity)}


def _steps() -> list[Step]:
    return [Step("square", f"x={x}", {"x": x}) for x in (-1, 1, 2, 3, 4, 5, 7, 9)]


@pytest.mark.parametrize("workers", [1, 2])
def test_batched_steps_are_cached_each_as_alone(tmp_path, workers):
    alone = Runner(tmp_path / "alone", TASKS, workers=1)
    alone.run(_steps())
    batched = Runner(tmp_path / "batched", TASKS, workers=workers, batches=BATCHES)
    stats = batched.run(_steps())
    assert sorted(s.name for s in stats.ran) == sorted(s.name for s in _steps())
    sizes = {}
    for step in _steps():
        a, b = alone.cache.path(step), batched.cache.path(step)
        assert (a / "value.txt").read_text() == (b / "value.txt").read_text()
        assert batched.cache.problem(step) is None
        sizes[step.config["x"]] = json.loads((b / STEP_FILE).read_text())["summary"]["batch"]
    # Odd x (1, 3, 5, 7, 9) and even x (2, 4) batch apart, split over the workers; -1 alone.
    odd, even = [sizes[x] for x in (1, 3, 5, 7, 9)], [sizes[x] for x in (2, 4)]
    assert sizes[-1] == 1
    assert (odd, even) == (([5] * 5, [2, 2]) if workers == 1 else ([3, 3, 3, 2, 2], [1, 1]))
    # Reused on the next run, batched or not.
    assert Runner(tmp_path / "batched", TASKS).run(_steps()).ran == []


def test_steps_with_other_inputs_batch_apart(tmp_path):
    ones = [Step("square", f"dep {k}", {"x": -1 - k}) for k in range(2)]
    steps = [Step("square", f"x={x} of {k}", {"x": x}, (ones[k],)) for k in (0, 1) for x in (1, 3)]
    runner = Runner(tmp_path, TASKS, batches=BATCHES)
    runner.run(steps)
    sizes = [json.loads((runner.cache.path(s) / STEP_FILE).read_text()) for s in steps]
    assert [info["summary"]["batch"] for info in sizes] == [2, 2, 2, 2]


def test_evaluation_seeds_and_worlds_in_lockstep_are_each_as_alone(tmp_path):
    from selfnav.reproduce.plan import eval_steps
    from selfnav.reproduce.profiles import get_profile
    from selfnav.reproduce.step_kinds import BATCHES as KIND_BATCHES
    from selfnav.reproduce.step_kinds import TASKS as KIND_TASKS

    profile = get_profile("smoke", seeds=3, unseen_worlds=1, decisions=150)
    steps = eval_steps(profile, "vfh", "vfh", {})
    alone = Runner(tmp_path / "alone", KIND_TASKS)
    alone.run(steps)
    together = Runner(tmp_path / "together", KIND_TASKS, batches=KIND_BATCHES)
    together.run(steps)
    shares = set()
    for step in steps:
        info = json.loads((together.cache.path(step) / STEP_FILE).read_text())
        mine = json.loads((alone.cache.path(step) / STEP_FILE).read_text())
        assert info["files"] == mine["files"]
        shares.add(info["seconds"])
    assert len(shares) == 1, "the six runs went as one batch, each with its share of the time"
    assert len({s.config["world"] for s in steps}) == 2 and len(steps) == 6
