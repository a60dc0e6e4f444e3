"""``selfnav evaluate --suite``: the generalisation table, sized small."""

from __future__ import annotations

import csv
import json

from selfnav.cli import main
from selfnav.evaluation.suite import WORLDS, run_suite, suite_world
from selfnav.sim.usability import goal_reachable


def test_the_suite_writes_every_cell_as_json_csv_markdown_and_a_figure(tmp_path, capsys):
    out = tmp_path / "suite"
    args = ["evaluate", "--suite", "greedy", "vfh", "--no-builtins", "--decisions", "6"]
    args += ["--suite-worlds", "forest,map", "--suite-realism", "none,harsh", "--quiet"]
    assert main([*args, "--out", str(out)]) == 0
    report = json.loads((out / "suite.json").read_text())
    rows = report["rows"]
    assert len(rows) == 2 * 2 * 2 * 2  # controllers x worlds x realism x static/moving
    assert {(r["world"], r["motion"]) for r in rows} == {
        (w, m) for w in ("forest", "map") for m in ("static", "moving")
    }
    for r in rows:
        assert abs(r["direction"]) <= 1.0 + 1e-9 and 0.0 <= r["collision_avoidance"] <= 1.0
        assert r["success_rate"] is None or 0.0 <= r["success_rate"] <= 1.0
        assert 0.5 < r["direction_bound"] <= 1.0  # shortest traverses from the start
    table = list(csv.DictReader((out / "suite.csv").read_text().splitlines()))
    assert len(table) == len(rows) and {"spl", "success_rate", "controller"} <= set(table[0])
    assert (out / "suite.png").stat().st_size > 1000
    assert "| greedy | forest | harsh | moving |" in (out / "suite.md").read_text()
    assert "| direction bound | direction / bound |" in (out / "suite.md").read_text()
    assert "| vfh | map | none | static |" in capsys.readouterr().out


def test_the_suite_gives_the_same_table_with_one_or_two_workers():
    kwargs = dict(worlds=("maze",), realisms=("urg04lx",), decisions=8, movers=3)
    one = run_suite(("vfh", "greedy"), workers=1, **kwargs).rows()
    two = run_suite(("vfh", "greedy"), workers=2, **kwargs).rows()
    assert one == two


def test_bad_suite_requests_name_the_problem(tmp_path, capsys):
    out = tmp_path / "s"
    assert main(["evaluate", "--suite", "--suite-worlds", "moon", "--out", str(out)]) == 2
    assert "unknown world 'moon'" in capsys.readouterr().err
    assert main(["evaluate", "--suite", "--goal", "1,1", "--out", str(out)]) == 2
    assert "--goal does not apply to --suite" in capsys.readouterr().err
    assert main(["evaluate", "vfh", "greedy", "--out", str(out)]) == 2
    assert "several go with --suite" in capsys.readouterr().err
    assert not out.exists()


def test_every_suite_world_is_passable_and_the_map_has_a_goal_point():
    for kind in WORLDS:
        world = suite_world(kind, moving=True, movers=4)
        assert len(world.movers) == 4 and goal_reachable(world)
    assert suite_world("map", moving=False, movers=0).goal is not None
