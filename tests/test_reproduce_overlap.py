"""What keeps both cores busy in a reproduction: long chains of steps start first, and
the figures that need no results are drawn while the steps run."""

from __future__ import annotations

from pathlib import Path

import pytest

from selfnav.reproduce.figures import FIGURES, EarlyFigures
from selfnav.reproduce.plan import plan
from selfnav.reproduce.profiles import get_profile
from selfnav.reproduce.runner import LOG_FILE, Runner, Step, StepCache


def _write(config: dict, inputs: list[Path], out: Path, context: dict) -> dict:
    (out / "x.txt").write_text(config["name"])
    return {}


TASKS = {"train": _write, "evaluate": _write}


def _ran_order(root: Path) -> list[str]:
    lines = (root / LOG_FILE).read_text().splitlines()
    return [line.split(" ", 5)[5] for line in lines if " ran " in line]


def test_the_longest_chain_runs_first_and_every_step_is_reported_done(tmp_path):
    # Four evaluations with no inputs come first in the plan; a network and the
    # evaluation waiting on it are the longer chain, so the network starts first.
    quick = [Step("evaluate", f"e{k}", {"name": f"e{k}"}) for k in range(4)]
    net = Step("train", "net", {"name": "net"})
    after = Step("evaluate", "after", {"name": "after"}, (net,))
    done: list[str] = []
    runner = Runner(tmp_path / "cache", TASKS, log=tmp_path / LOG_FILE)
    runner.on_step = lambda step: done.append(step.name)
    runner.run([*quick, after])
    assert _ran_order(tmp_path) == ["net", "e0", "e1", "e2", "e3", "after"]
    assert sorted(done) == sorted(["net", "after", "e0", "e1", "e2", "e3"])
    # Reused steps are reported too (a caller waiting on them need not look twice).
    done.clear()
    runner.run([*quick, after])
    assert sorted(done) == sorted(["net", "after", "e0", "e1", "e2", "e3"])


def test_early_figures_draw_the_world_at_once_and_wait_for_their_steps(tmp_path):
    the_plan = plan(get_profile("smoke"))
    figures = EarlyFigures(the_plan, StepCache(tmp_path / "cache"), tmp_path)
    drawn = figures.finish()  # no step done: only the figures of the world alone
    assert sorted(drawn) == ["fig2", "figA1"]
    assert all((tmp_path / FIGURES[name]).is_file() for name in drawn)


def test_an_early_figure_that_fails_raises_in_the_caller(tmp_path):
    the_plan = plan(get_profile("smoke"))
    figures = EarlyFigures(the_plan, StepCache(tmp_path / "cache"), tmp_path)
    # Said done, but the network's files are not there: figure A2 cannot be drawn.
    for row in the_plan.rows:
        for model in row.models:
            figures.step_done(model)
    with pytest.raises(FileNotFoundError):
        figures.finish()
