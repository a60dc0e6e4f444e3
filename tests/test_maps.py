"""Worlds from ROS map_server maps: reading, merging cells, scanning, and bad maps.

The test maps are drawn here (PGM via Pillow plus a YAML file), so each test
knows every cell it put in.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from PIL import Image

from selfnav import Pose, Simulator, World
from selfnav.cli import main
from selfnav.sim import maps
from selfnav.sim.lidar import Lidar, cast_scan
from selfnav.sim.shapes import WorldError

RES = 0.05
ORIGIN = (-2.0, -1.5, 0.0)


def draw_test_map(seed: int = 0) -> np.ndarray:
    """Solid cells (rows, cols), row 0 at the *top* as in the image: walls, rooms, clutter."""
    rng = np.random.default_rng(seed)
    rows, cols = 120, 160  # 6 x 8 m
    g = np.zeros((rows, cols), bool)
    g[:2], g[-2:], g[:, :2], g[:, -2:] = True, True, True, True
    g[60:63, :100] = True  # an east-west wall with a way round at the east end
    g[:40, 100:103] = True  # a north-south wall from the top
    for _ in range(25):
        i, j = rng.integers(5, cols - 10), rng.integers(5, rows - 10)
        g[j : j + rng.integers(1, 6), i : i + rng.integers(1, 6)] = True
    g[95:115, 5:25] = False  # the start corner stays clear
    g[63:118, 30:50] = False  # and a lane up to the east-west wall
    return g


def write_map(folder: Path, solid: np.ndarray, name: str = "map", **overrides) -> Path:
    """Write ``solid`` (True = occupied; row 0 at the top) as PGM + YAML; returns the YAML."""
    pixels = np.where(solid, 0, 254).astype(np.uint8)
    Image.fromarray(pixels, mode="L").save(folder / f"{name}.pgm")
    fields = {
        "image": f"{name}.pgm",
        "resolution": RES,
        "origin": list(ORIGIN),
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
        "start_zones": [[ORIGIN[0] + 0.75, ORIGIN[1] + 0.75, 0.3]],
    }
    fields.update(overrides)
    fields = {k: v for k, v in fields.items() if v is not None}
    path = folder / f"{name}.yaml"
    path.write_text("".join(f"{k}: {json.dumps(v)}\n" for k, v in fields.items()))
    return path


@pytest.fixture(scope="module")
def map_world(tmp_path_factory) -> tuple[World, np.ndarray]:
    folder = tmp_path_factory.mktemp("map")
    solid = draw_test_map()
    return World.from_map(write_map(folder, solid)), solid[::-1]


# -- merging cells -------------------------------------------------------------------------


@settings(max_examples=60, deadline=None)
@given(
    st.integers(1, 12).flatmap(
        lambda r: st.integers(1, 12).flatmap(
            lambda c: st.lists(st.booleans(), min_size=r * c, max_size=r * c).map(
                lambda v: np.array(v, bool).reshape(r, c)
            )
        )
    )
)
def test_merged_rectangles_cover_exactly_the_solid_cells_once(solid):
    cover = np.zeros(solid.shape, int)
    for i0, j0, i1, j1 in maps.merge_cells(solid):
        assert i0 < i1 and j0 < j1
        cover[j0:j1, i0:i1] += 1
    assert np.array_equal(cover, solid.astype(int))


def test_a_wall_becomes_one_rectangle_not_one_per_cell():
    solid = np.zeros((50, 200), bool)
    solid[10:13, 5:190] = True
    solid[20:45, 50:53] = True
    assert len(maps.merge_cells(solid)) == 2


# -- reading maps ----------------------------------------------------------------------------


def test_map_world_has_the_images_size_and_few_boxes(map_world):
    world, solid = map_world
    assert world.width == pytest.approx(solid.shape[1] * RES)
    assert world.length == pytest.approx(solid.shape[0] * RES)
    assert len(world.boxes) < solid.sum() / 10
    area = sum(b.w * b.h for b in world.boxes)
    assert area == pytest.approx(solid.sum() * RES * RES)


def test_start_is_read_in_the_map_frame(map_world):
    world, _ = map_world
    zone = world.start_zones[0]
    assert (zone.x, zone.y, zone.r) == pytest.approx((0.75, 0.75, 0.3))
    assert world.frame is not None
    assert world.frame.to_map(zone.x, zone.y) == pytest.approx((ORIGIN[0] + 0.75, ORIGIN[1] + 0.75))


def test_map_world_round_trips_as_format_2(map_world, tmp_path):
    world, _ = map_world
    world.save(tmp_path / "W.json")
    data = json.loads((tmp_path / "W.json").read_text())
    assert data["format"] == "selfnav-world/2"
    assert data["map_frame"] == {"x": ORIGIN[0], "y": ORIGIN[1], "yaw": 0.0}
    again = World.load(tmp_path / "W.json")
    assert again == world and again.world_id == world.world_id


def test_paper_worlds_stay_format_1_byte_for_byte(tmp_path):
    world = World.generate(seed=3)
    assert json.loads(world.to_json())["format"] == "selfnav-world/1"
    v1 = dict(json.loads(world.to_json()))
    assert World.from_dict(v1) == world
    v1["goal"] = {"x": 1.0, "y": 1.0, "r": 0.5}
    with pytest.raises(WorldError, match="unknown top-level"):
        World.from_dict(v1)  # version 1 has no goal


def test_negate_and_the_thresholds_follow_map_server(tmp_path):
    pixels = np.array([[0, 100, 200, 254]], np.uint8)  # p = 1.0, .61, .22, .004
    Image.fromarray(pixels, mode="L").save(tmp_path / "m.pgm")
    spec = maps.MapSpec(tmp_path / "m.pgm", RES, (0, 0, 0))
    assert maps.read_occupancy(spec).tolist() == [[True, True, True, False]]
    assert maps.read_occupancy(spec, unknown="free").tolist() == [[True, False, False, False]]
    negated = maps.MapSpec(tmp_path / "m.pgm", RES, (0, 0, 0), negate=True)
    assert maps.read_occupancy(negated, unknown="free").tolist() == [[False, False, True, True]]
    raw = np.array([[0, 50, 100, 255]], np.uint8)
    Image.fromarray(raw, mode="L").save(tmp_path / "r.png")
    spec_raw = maps.MapSpec(tmp_path / "r.png", RES, (0, 0, 0), mode="raw")
    assert maps.read_occupancy(spec_raw, unknown="free").tolist() == [[False, False, True, False]]


def test_rgb_images_are_read_as_grey(tmp_path):
    solid = draw_test_map()
    path = write_map(tmp_path, solid)
    rgb = np.repeat(np.where(solid, 0, 254).astype(np.uint8)[..., None], 3, axis=2)
    Image.fromarray(rgb, mode="RGB").save(tmp_path / "rgb.png")
    text = path.read_text().replace('"map.pgm"', '"rgb.png"')
    (tmp_path / "rgb.yaml").write_text(text)
    assert World.from_map(tmp_path / "rgb.yaml").boxes == World.from_map(path).boxes


# -- the simulator on a map agrees with the grid itself ----------------------------------------


def grid_cast(solid: np.ndarray, x: float, y: float, angle: float, max_range: float) -> float:
    """Amanatides-Woo traversal of the occupancy grid (row 0 at the bottom): distance to
    the first solid cell, or to the grid's edge (the map's walls lie outside it)."""
    rows, cols = solid.shape
    dx, dy = math.cos(angle), math.sin(angle)
    i, j = int(x // RES), int(y // RES)
    step_i, step_j = (1 if dx > 0 else -1), (1 if dy > 0 else -1)
    next_x = (i + (dx > 0)) * RES
    next_y = (j + (dy > 0)) * RES
    t_x = (next_x - x) / dx if dx else math.inf
    t_y = (next_y - y) / dy if dy else math.inf
    dt_x, dt_y = (RES / abs(dx) if dx else math.inf), (RES / abs(dy) if dy else math.inf)
    t = 0.0
    while t <= max_range + RES:
        if t_x < t_y:
            i, t, t_x = i + step_i, t_x, t_x + dt_x
        else:
            j, t, t_y = j + step_j, t_y, t_y + dt_y
        if not (0 <= i < cols and 0 <= j < rows) or solid[j, i]:
            return t
    return math.inf


def test_scans_agree_with_a_ray_cast_on_the_occupancy_grid(map_world):
    world, solid = map_world
    sim = Simulator(world, seed=0)
    rng = np.random.default_rng(7)
    cfg = sim.lidar.config
    angles = cfg.angles()
    checked = 0
    for _ in range(400):
        x, y = rng.uniform(0, world.width), rng.uniform(0, world.length)
        if not world.is_free((x, y), 0.05):
            continue
        yaw = rng.uniform(-math.pi, math.pi)
        ranges = sim.lidar.scan(x, y, yaw)
        for b in range(0, cfg.beams, 5):
            ref = grid_cast(solid, x, y, yaw + angles[b], cfg.max_range_m)
            got = ranges[b]
            if math.isinf(got):
                assert ref > cfg.max_range_m - RES, (x, y, yaw, b, ref)
            else:
                assert abs(got - ref) <= RES, (x, y, yaw, b, got, ref)
            checked += 1
        if checked > 3000:
            break
    assert checked > 3000


def test_the_indexed_caster_gives_the_per_polygon_casters_ranges(map_world):
    world, _ = map_world
    lidar = Lidar(world.obstacles)
    args = lidar._args()[:9]
    rng = np.random.default_rng(3)
    pts = rng.uniform((0, 0), (world.width, world.length), (300, 2))
    poses = np.column_stack([pts, rng.uniform(-math.pi, math.pi, 300)])
    batch = lidar.scan_many(poses)
    for pose, row in zip(poses, batch, strict=True):
        ref = np.empty(lidar.config.beams)
        cast_scan(pose[0], pose[1], pose[2], *args, ref)
        assert np.array_equal(ref, row, equal_nan=True)
        assert np.array_equal(lidar.scan(*pose), row, equal_nan=True)


def test_the_robot_collides_with_a_maps_wall(map_world):
    world, _solid = map_world
    sim = Simulator(world, seed=0)
    # Start below the east-west wall (image rows 60..62 = world rows 57..59), head north.
    y_wall = 57 * RES
    sim.reset(Pose(2.0, y_wall - 1.0, math.pi / 2))
    for _ in range(5):
        r = sim.step("STRAIGHT")
        if r.collided:
            break
    assert r.collided
    assert r.pose.y == pytest.approx(y_wall - 0.30, abs=1e-6)


# -- the command line and bad maps -------------------------------------------------------------


def test_cli_from_map_writes_a_world(tmp_path, capsys):
    path = write_map(tmp_path, draw_test_map())
    out = tmp_path / "W.json"
    goal = f"{ORIGIN[0] + 7.0},{ORIGIN[1] + 5.0}"
    assert main(["world", "--from-map", str(path), f"--goal={goal}", "--out", str(out)]) == 0
    world = World.load(out)
    assert world.goal is not None and (world.goal.x, world.goal.y) == pytest.approx((7.0, 5.0))
    assert world.boxes == World.from_map(path).boxes
    assert str(out) in capsys.readouterr().out


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"image": "missing.pgm"}, "image"),
        ({"resolution": None}, "resolution: missing"),
        ({"resolution": "fine"}, "resolution: expected a number"),
        ({"resolution": 0}, "resolution: must be > 0"),
        ({"resolution": -0.05}, "resolution: must be > 0"),
        ({"origin": [0, "x", 0]}, "origin[1]"),
        ({"origin": [0, 0]}, "origin"),
        ({"occupied_thresh": None}, "occupied_thresh: missing"),
        ({"free_thresh": "low"}, "free_thresh: expected a number"),
        ({"mode": "colour"}, "mode"),
        ({"image": "notimage.pgm"}, "image"),
        ({"start_zones": [[ORIGIN[0] + 5.0, ORIGIN[1] + 3.05, 0.3]]}, "start_zones[0]"),
        ({"start_zones": []}, "start_zones: missing"),
        ({"goal": [ORIGIN[0] + 0.05, ORIGIN[1] + 0.05]}, "goal"),
    ],
)
def test_bad_maps_fail_with_one_line_naming_the_field(tmp_path, capsys, change, field):
    path = write_map(tmp_path, draw_test_map(), **change)
    (tmp_path / "notimage.pgm").write_text("this is not an image\n")
    out = tmp_path / "W.json"
    assert main(["world", "--from-map", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert field in err, err
    assert not out.exists()


def test_a_start_flag_inside_an_obstacle_is_refused(tmp_path, capsys):
    path = write_map(tmp_path, draw_test_map())
    out = tmp_path / "W.json"
    inside = f"{ORIGIN[0] + 0.02},{ORIGIN[1] + 3.0}"  # in the west wall
    assert main(["world", "--from-map", str(path), f"--start={inside}", "--out", str(out)]) == 2
    assert "start_zones[0]" in capsys.readouterr().err
    assert not out.exists()


def test_a_yaml_that_is_not_a_mapping_is_refused(tmp_path):
    (tmp_path / "m.yaml").write_text("- just\n- a list\n")
    with pytest.raises(WorldError, match="YAML mapping"):
        World.from_map(tmp_path / "m.yaml")


@pytest.mark.parametrize(
    ("extra", "field"),
    [
        ({"goal": {"x": 5.0, "y": 5.0, "r": -1.0}}, "goal.r"),
        ({"goal": {"x": 5.0, "y": 5.0}}, "goal.r: missing"),
        ({"goal": {"x": 50.0, "y": 5.0, "r": 1.0}}, "goal"),
        ({"goal": {"x": 3.0, "y": 10.0, "r": 1.0}}, "goal"),  # inside boxes[0]
        ({"map_frame": {"x": 0.0, "y": "a", "yaw": 0.0}}, "map_frame.y"),
        ({"kind": 3}, "kind"),
    ],
)
def test_bad_format_2_fields_are_named(extra, field):
    data = {
        "format": "selfnav-world/2",
        "width": 20.0,
        "length": 20.0,
        "boxes": [{"x": 3.0, "y": 10.0, "w": 1.0, "h": 1.0}],
        "start_zones": [{"x": 1.0, "y": 1.0, "r": 0.5}],
        **extra,
    }
    with pytest.raises(WorldError, match=field.replace("[", r"\[")):
        World.from_dict(data)
