"""The animated replay: a real GIF with one frame per drawn decision."""

import numpy as np
import pytest
from PIL import Image

from selfnav import Simulator, World
from selfnav.cli import main
from selfnav.controllers import GreedyController
from selfnav.evaluation.rollout import drive
from selfnav.viz.animation import animate_run, frame_indices


def test_frame_indices_thin_evenly_to_the_cap():
    assert list(frame_indices(10, every=3)) == [0, 3, 6, 9]
    picked = frame_indices(1000, max_frames=50)
    assert len(picked) == 50 and picked[0] == 0 and picked[-1] == 999
    with pytest.raises(ValueError):
        frame_indices(10, every=0)


def test_animate_cli_writes_a_gif_whose_frames_change(tmp_path):
    assert main(["demo", "--out", str(tmp_path), "--decisions", "12"]) == 0
    out = tmp_path / "replay.gif"
    assert main(["animate", str(tmp_path), "--out", str(out), "--every", "2"]) == 0
    with Image.open(out) as gif:
        assert gif.format == "GIF" and gif.n_frames == 6
        first = np.asarray(gif.convert("RGB")).copy()
        gif.seek(5)
        last = np.asarray(gif.convert("RGB"))
    assert first.std() > 10  # something is drawn
    assert (first != last).any()  # and it moves


def test_bad_output_names_and_runs_without_scans_are_refused(tmp_path):
    world = World.generate(seed=0)
    run = drive(Simulator(world, seed=0), GreedyController(), 3)
    with pytest.raises(ValueError, match=r"\.gif or an \.mp4"):
        animate_run(run, world, tmp_path / "a.avi")
    bare = type(run)(
        run.starts,
        run.ends,
        run.decisions,
        run.bearings_deg,
        run.collided,
        run.reached_goal,
        run.path_length_m,
    )
    with pytest.raises(ValueError, match="without scans"):
        animate_run(bare, world, tmp_path / "a.gif")
