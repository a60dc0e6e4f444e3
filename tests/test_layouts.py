"""Layout kinds: seeded, valid, passable for the bumper, and available from the CLI."""

from __future__ import annotations

import hashlib
import itertools
import json
import math

import numpy as np
import pytest

from selfnav import Box, Simulator, StartZone, World
from selfnav.cli import main
from selfnav.sim import arena_variants, layouts, starts
from selfnav.sim.starts import StartCheck

KINDS = list(layouts.BUILT)
#: Worlds as generated (sha256 of ``to_json()``, first 16 hex digits): a kind and seed
#: give these bytes. The box fields' are older than the shared registry; the built
#: layouts' date from their fair start zones.
BEFORE = {
    ("arena", 1000): "49383e855f421eae",
    ("rotated", 1000): "acd90cb209c92c64",
    ("walls", 4): "1b76537e39682d44",
    ("corridors", 1000): "ddf2dfd172f404d4",
    ("office", 4): "8fb753fd0b25a874",
    ("maze", 1000): "e954214bdca2466f",
    ("forest", 0): "1b3e524e97d34914",
}


@pytest.fixture(scope="module", params=KINDS)
def layout(request) -> World:
    return layouts.generate(request.param, seed=4)


def test_same_kind_and_seed_same_world_byte_for_byte(layout):
    again = layouts.generate(layout.kind, seed=4)
    assert again.to_json() == layout.to_json()
    assert layouts.generate(layout.kind, seed=5).to_json() != layout.to_json()


@pytest.mark.parametrize(("kind", "seed"), sorted(BEFORE))
def test_one_registry_keeps_every_kinds_worlds_byte_for_byte(kind, seed):
    digest = hashlib.sha256(layouts.generate(kind, seed).to_json().encode()).hexdigest()
    assert digest[:16] == BEFORE[kind, seed]


def test_the_registry_holds_the_box_fields_and_the_built_layouts():
    assert (*layouts.BOX_FIELDS, *layouts.BUILT) == layouts.KINDS
    assert arena_variants.LAYOUTS == layouts.KINDS  # the old name reads the one registry
    rotated = layouts.generate("rotated", seed=3)
    assert rotated.to_json() == World.generate(seed=3, rotated=True).to_json()
    assert layouts.parse_kinds("all") == layouts.KINDS[1:]
    assert layouts.parse_kinds(" maze, dense ") == ("maze", "dense")
    with pytest.raises(ValueError, match="--layouts: unknown layout kind 'castle'"):
        layouts.parse_kinds("maze,castle")


def test_every_layout_is_passable_from_the_start_zone_to_the_goal_end(layout):
    reach = layouts.passable(layout)
    assert reach.to_goal
    # Every start zone's centre is in the component flooded from zone 0.
    for zone in layout.start_zones:
        j, i = int(zone.y // reach.cell_m), int(zone.x // reach.cell_m)
        assert reach.reachable[j, i], zone


def test_no_random_start_in_a_layout_is_doomed(layout):
    # The robot can neither stop nor turn on the spot: from a start facing a wall too
    # closely every sequence of moves collides. Random resets (the simulator's own draws,
    # not the grid the layouts are checked on) all have a move that survives S moves.
    sim = Simulator(layout, seed=1)
    starts = np.array([sim.reset().as_array() for _ in range(300)])
    assert not StartCheck(layout).doomed(starts).any()


def test_start_zones_are_spread_over_the_course(layout):
    zones = layout.start_zones
    gaps = [math.hypot(a.x - b.x, a.y - b.y) for a, b in itertools.combinations(zones, 2)]
    assert min(gaps) >= layouts.ZONE_SPACING_M
    # Starts in the far half too, not only in the open south where zone 0 is.
    assert max(z.y for z in zones) > layout.length / 2


def test_a_start_zone_facing_a_wall_from_too_close_is_not_kept():
    # A corridor 2 m wide: the robot's tightest turn (0.95 m radius) cannot fit across it.
    walls = (Box(4.0, 10.0, 6.0, 0.1), Box(4.0, 12.1, 6.0, 0.1))
    cramped = World(8.0, 20.0, walls, (StartZone(4.0, 2.0, 0.5), StartZone(4.0, 11.05, 0.5)))
    check = StartCheck(cramped)
    zone_0, corridor = cramped.start_zones
    assert check.fair(zone_0) and not check.fair(corridor)
    (fine, checked), (lost, _) = check.counts()
    assert fine == 0 and checked == 25 * starts.YAWS
    # Facing north or south across the corridor, from anywhere in the zone.
    assert 0 < lost < checked


def test_layout_worlds_load_back_as_format_2_with_their_kind(layout, tmp_path):
    layout.save(tmp_path / "W.json")
    data = json.loads((tmp_path / "W.json").read_text())
    assert data["format"] == "selfnav-world/2" and data["kind"] == layout.kind
    assert World.load(tmp_path / "W.json") == layout


def test_the_simulator_runs_in_every_layout(layout):
    sim = Simulator(layout, seed=0)
    for _ in range(20):
        sim.reset()
        assert np.isfinite(sim.scan()).any()
        sim.step("STRAIGHT")


def test_the_arena_kind_is_the_papers_arena():
    assert layouts.generate("arena", seed=2).to_json() == World.generate(seed=2).to_json()


def test_a_wall_across_the_world_makes_it_impassable():
    zone = StartZone(10.0, 2.0, 0.75)
    open_world = World(20.0, 30.0, (Box(10.0, 15.0, 18.0, 0.2),), (zone,))
    closed = World(20.0, 30.0, (Box(10.0, 15.0, 20.0, 0.2),), (zone,))
    narrow = World(20.0, 30.0, (Box(4.9, 15.0, 9.8, 0.2), Box(15.15, 15.0, 9.7, 0.2)), (zone,))
    assert layouts.passable(open_world).to_goal
    assert not layouts.passable(closed).to_goal
    assert not layouts.passable(narrow).to_goal  # a 0.5 m gap: the 0.6 m bumper cannot pass


def test_unknown_kinds_are_refused():
    with pytest.raises(ValueError, match="unknown layout kind"):
        layouts.generate("castle", 0)


def test_cli_world_kind(tmp_path, capsys):
    out, png = tmp_path / "W.json", tmp_path / "W.png"
    assert (
        main(["world", "--kind", "maze", "--seed", "3", "--out", str(out), "--png", str(png)]) == 0
    )
    assert World.load(out) == layouts.generate("maze", 3)
    assert main(["world", "--kind", "dense", "--seed", "3", "--out", str(out)]) == 0
    assert World.load(out) == layouts.generate("dense", 3)  # a box field, same registry
    assert png.stat().st_size > 1000
    assert main(["world", "--kind", "maze", "--rotated", "--out", str(out)]) == 2
    assert "--rotated" in capsys.readouterr().err
