"""Smoke tests of the ``selfnav`` command line: world, scan, demo and every ``--help``.

Commands run in-process through :func:`selfnav.cli.main` (fast, and their exit
status is returned); one test runs the installed ``selfnav`` script for real.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from selfnav import Box, StartZone, World
from selfnav.cli import main

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def assert_real_png(path: Path) -> None:
    """A PNG file that decodes, has some size, and is not one flat colour."""
    assert path.read_bytes()[:8] == PNG_SIGNATURE
    with Image.open(path) as image:
        image.load()
        assert image.width > 100 and image.height > 100
        pixels = np.asarray(image.convert("L"))
    assert pixels.std() > 5.0
    assert len(np.unique(pixels)) > 10


def one_line_error(stderr: str) -> str:
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    assert "Traceback" not in stderr
    return lines[0]


@pytest.fixture(scope="module")
def world_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("cli") / "W.json"
    assert main(["world", "--seed", "1", "--out", str(path)]) == 0
    return path


# -- selfnav world ---------------------------------------------------------------------


def test_world_writes_the_seeded_world_and_its_picture(tmp_path, capsys):
    out, png = tmp_path / "W.json", tmp_path / "A.png"
    assert main(["world", "--seed", "1", "--out", str(out), "--png", str(png)]) == 0
    world = World.load(out)
    assert out.read_text() == World.generate(seed=1).to_json()
    assert len(world.boxes) >= 120
    assert_real_png(png)
    assert str(out) in capsys.readouterr().out


def test_world_rotated_option(tmp_path):
    out = tmp_path / "R.json"
    assert main(["world", "--seed", "2", "--rotated", "--out", str(out)]) == 0
    assert any(b.yaw != 0.0 for b in World.load(out).boxes)


def test_world_check_accepts_a_good_file(world_file, capsys):
    assert main(["world", "--check", str(world_file)]) == 0
    out = capsys.readouterr().out
    assert "valid" in out
    assert World.load(world_file).world_id in out


def test_world_check_reports_doomed_starts(tmp_path, capsys):
    # A zone across a 2 m corridor: facing a wall, the robot cannot turn away in time.
    walls = (Box(4.0, 10.0, 6.0, 0.1), Box(4.0, 12.1, 6.0, 0.1))
    zones = (StartZone(4.0, 2.0, 0.5), StartZone(4.0, 11.05, 0.5))
    path = tmp_path / "cramped.json"
    World(8.0, 20.0, walls, zones).save(path)
    assert main(["world", "--check", str(path)]) == 0
    out = capsys.readouterr().out
    assert "start_zones[1]: " in out and "starts checked are doomed" in out
    assert "start_zones[0]: " not in out and "every start zone is fair" not in out
    World(8.0, 20.0, walls, zones[:1]).save(path)
    assert main(["world", "--check", str(path)]) == 0
    assert "every start zone is fair" in capsys.readouterr().out


def test_world_check_can_draw_with_tiles(world_file, tmp_path):
    png = tmp_path / "tiles.png"
    assert main(["world", "--check", str(world_file), "--png", str(png), "--tiles"]) == 0
    assert_real_png(png)


@pytest.mark.parametrize(
    ("edit", "field"),
    [
        (lambda d: d["boxes"][0].update(w=-1.0), "boxes[0].w"),
        (lambda d: d.update(format="selfnav-world/9"), "format"),
        (lambda d: d["boxes"][0].update(x=25.0), "boxes[0]"),
        (lambda d: d.pop("start_zones"), "start_zones"),
        (
            lambda d: d["start_zones"][0].update(x=d["boxes"][0]["x"], y=d["boxes"][0]["y"]),
            "start_zones[0]",
        ),
    ],
)
def test_world_check_rejects_a_bad_file_in_one_line(world_file, tmp_path, capsys, edit, field):
    data = json.loads(world_file.read_text())
    edit(data)
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(data))
    assert main(["world", "--check", str(bad)]) == 2
    line = one_line_error(capsys.readouterr().err)
    assert field in line
    assert str(bad) in line


def test_world_check_rejects_malformed_and_missing_files(tmp_path, capsys):
    broken = tmp_path / "broken.json"
    broken.write_text('{"format": ')
    assert main(["world", "--check", str(broken)]) == 2
    assert "JSON" in one_line_error(capsys.readouterr().err)
    assert main(["world", "--check", str(tmp_path / "missing.json")]) == 2
    assert "missing.json" in one_line_error(capsys.readouterr().err)


def test_world_needs_out_or_check(capsys):
    with pytest.raises(SystemExit) as caught:
        main(["world", "--seed", "1"])
    assert caught.value.code == 2


# -- selfnav scan ----------------------------------------------------------------------


def test_scan_draws_the_scan_and_its_images(world_file, tmp_path, capsys):
    zone = World.load(world_file).start_zones[0]
    png = tmp_path / "P.png"
    argv = ["scan", "--world", str(world_file), "--at", f"{zone.x},{zone.y}", "--bearing", "30"]
    assert main([*argv, "--png", str(png)]) == 0
    assert_real_png(png)
    assert str(png) in capsys.readouterr().out


def test_scan_with_a_goal_bearing(world_file, tmp_path):
    zone = World.load(world_file).start_zones[1]
    png = tmp_path / "G.png"
    argv = ["scan", "--world", str(world_file), "--at", f"{zone.x},{zone.y}", "--bearing", "200"]
    assert main([*argv, "--goal-bearing", "90", "--png", str(png)]) == 0
    assert_real_png(png)


def test_scan_inside_a_box_is_a_one_line_error(world_file, tmp_path, capsys):
    box = World.load(world_file).boxes[0]
    png = tmp_path / "P.png"
    argv = ["scan", "--world", str(world_file), "--at", f"{box.x},{box.y}", "--bearing", "0"]
    assert main([*argv, "--png", str(png)]) == 2
    assert "not free" in one_line_error(capsys.readouterr().err)
    assert not png.exists()


@pytest.mark.parametrize(("flag", "value"), [("--at", "10"), ("--at", "a,b"), ("--bearing", "nan")])
def test_scan_rejects_bad_arguments(world_file, tmp_path, capsys, flag, value):
    argv = {"--world": str(world_file), "--at": "10,2", "--bearing": "0", "--png": "x.png"}
    argv[flag] = value
    with pytest.raises(SystemExit) as caught:
        main(["scan", *[part for pair in argv.items() for part in pair]])
    assert caught.value.code == 2
    assert flag in capsys.readouterr().err


# -- selfnav demo ----------------------------------------------------------------------


def test_demo_writes_world_pictures_and_summary(tmp_path):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--decisions", "50"]) == 0
    for name in ("world.json", "arena.png", "scan.png", "summary.json"):
        assert (out / name).is_file(), name
    world = World.load(out / "world.json")
    summary = json.loads((out / "summary.json").read_text())
    assert summary["decisions"] == 50
    assert summary["world_id"] == world.world_id
    assert 0 <= summary["collisions"] <= 50
    assert 0 < summary["path_length_m"] <= 50 * 0.45 + 1e-9
    assert_real_png(out / "arena.png")
    assert_real_png(out / "scan.png")


# -- help ------------------------------------------------------------------------------


@pytest.mark.parametrize("command", [[], ["world"], ["scan"], ["demo"]])
def test_help_on_every_command_exits_0(command, capsys):
    with pytest.raises(SystemExit) as caught:
        main([*command, "--help"])
    assert caught.value.code == 0
    assert "usage: selfnav" in capsys.readouterr().out


def test_the_installed_script_answers_help():
    script = Path(sys.executable).with_name("selfnav")
    executable = str(script) if script.exists() else shutil.which("selfnav")
    assert executable, "the selfnav script is not installed"
    done = subprocess.run(
        [executable, "--help"], capture_output=True, text=True, timeout=120, check=False
    )
    assert done.returncode == 0, done.stderr
    for command in ("world", "scan", "demo"):
        assert command in done.stdout
