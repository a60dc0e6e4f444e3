"""The window, headless: SDL's dummy video driver and synthetic key events."""

import os

os.environ["SDL_VIDEODRIVER"] = "dummy"

import numpy as np
import pyarrow.dataset as ds
import pytest

pygame = pytest.importorskip("pygame", reason="the window extra: pip install selfnav[window]")

from selfnav import Pose, Simulator, World
from selfnav.collection.manual import ManualSession
from selfnav.controllers import GreedyController
from selfnav.evaluation.rollout import drive
from selfnav.viz.window import View, drive_by_hand, replay, watch_live


@pytest.fixture(scope="module")
def world():
    return World.generate(seed=0)


@pytest.fixture
def view(world):
    v = View(world)
    yield v
    v.close()


def _press(*keys):
    for key in keys:
        pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=key, mod=0, unicode=""))


def test_arrow_keys_drive_and_every_move_is_a_human_record(world, view, tmp_path):
    sim = Simulator(world, seed=0)
    session = ManualSession(sim, tmp_path, seed=0, chunk=2)
    _press(pygame.K_UP, pygame.K_LEFT, pygame.K_RIGHT)
    drive_by_hand(session, view, max_frames=3, fps=1000)
    assert session.decisions == 3
    table = ds.dataset(tmp_path, format="parquet").to_table()
    assert table.column("decision").to_pylist() == ["STRAIGHT", "LEFT", "RIGHT"]
    assert set(table.column("source").to_pylist()) == {"human"}
    assert len(session.shards) == 2  # a chunk of 2, then the rest at the end
    frame = view.pixels()
    assert frame.shape == (600, 920, 3) and frame.std() > 10


def test_escape_stops_and_saves(world, view, tmp_path):
    session = ManualSession(Simulator(world, seed=0), tmp_path, seed=0)
    _press(pygame.K_UP, pygame.K_ESCAPE, pygame.K_UP)
    drive_by_hand(session, view, max_frames=50, fps=1000)
    assert session.decisions == 0  # Esc came in the same batch: nothing after it is driven
    _press(pygame.K_UP)
    drive_by_hand(session, view, max_frames=1, fps=1000)
    _press(pygame.K_q)
    drive_by_hand(session, view, max_frames=50, fps=1000)
    assert session.decisions == 1
    assert ds.dataset(tmp_path, format="parquet").count_rows() == 1


def test_the_protocol_resets_after_five_decisions_facing_the_goal(world, tmp_path):
    sim = Simulator(world, seed=0)
    sim.reset(Pose(10.0, 2.0, np.pi / 2))  # facing north, open ahead
    session = ManualSession(sim, None)
    for _ in range(5):
        session.apply("STRAIGHT")
    assert session.resets == 1 and session.episode == 1


def test_new_sessions_never_overwrite_saved_shards(world, tmp_path):
    for _ in range(2):
        session = ManualSession(Simulator(world, seed=0), tmp_path, seed=0)
        session.apply("LEFT")
        session.flush()
    assert ds.dataset(tmp_path, format="parquet").count_rows() == 2


def test_watch_live_and_replay_show_frames(world, view):
    sim = Simulator(world, seed=0)
    assert watch_live(sim, GreedyController(), 4, view, fps=1000) == 4
    run = drive(Simulator(world, seed=1), GreedyController(), 5)
    assert replay(run, view, fps=1000) == 5
    assert view.pixels().std() > 10


def test_watch_cli_replays_a_saved_run(tmp_path):
    from selfnav.cli import main

    assert main(["demo", "--out", str(tmp_path), "--decisions", "5"]) == 0
    assert main(["watch", str(tmp_path), "--fps", "1000"]) == 0
