"""The seeded arena generator: determinism and SPEC section 2's density rules.

Gaps are measured here with independent geometry (exact rectangle distance for
axis-aligned boxes; separating axes plus vertex-edge distances for rotated ones).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from selfnav import ArenaConfig, World, WorldError


def corners(world: World) -> np.ndarray:
    """(n, 4, 2) box corners, worked out from centre, size and yaw."""
    out = []
    for b in world.boxes:
        c, s = math.cos(b.yaw), math.sin(b.yaw)
        local = [(-b.w / 2, -b.h / 2), (b.w / 2, -b.h / 2), (b.w / 2, b.h / 2), (-b.w / 2, b.h / 2)]
        out.append([(b.x + c * u - s * v, b.y + s * u + c * v) for u, v in local])
    return np.array(out)


def pairwise_gaps(world: World) -> np.ndarray:
    """(n, n) edge-to-edge distances between boxes (0 where they overlap; inf on the diagonal)."""
    p = corners(world)
    n = len(p)
    i, j = np.triu_indices(n, 1)
    a, b = p[i], p[j]  # (m, 4, 2)

    def vertex_edge(points, polys):
        start = polys
        edge = np.roll(polys, -1, axis=1) - start
        w = points[:, :, None, :] - start[:, None, :, :]
        t = np.clip((w * edge[:, None]).sum(-1) / (edge * edge).sum(-1)[:, None], 0, 1)
        d = w - t[..., None] * edge[:, None]
        return np.hypot(d[..., 0], d[..., 1]).min(axis=(1, 2))

    gap = np.minimum(vertex_edge(a, b), vertex_edge(b, a))
    separated = np.zeros(len(i), dtype=bool)
    for polys in (a, b):
        for e in range(2):
            edge = polys[:, e + 1] - polys[:, e]
            axis = np.stack([-edge[:, 1], edge[:, 0]], axis=-1)
            pa = np.einsum("mvk,mk->mv", a, axis)
            pb = np.einsum("mvk,mk->mv", b, axis)
            separated |= (pa.max(1) < pb.min(1)) | (pb.max(1) < pa.min(1))
    out = np.full((n, n), np.inf)
    out[i, j] = out[j, i] = np.where(separated, gap, 0.0)
    return out


def axis_aligned_gaps(world: World) -> np.ndarray:
    rows = np.array([b.as_row() for b in world.boxes])
    dx = np.abs(rows[:, None, 0] - rows[None, :, 0]) - (rows[:, None, 2] + rows[None, :, 2]) / 2
    dy = np.abs(rows[:, None, 1] - rows[None, :, 1]) - (rows[:, None, 3] + rows[None, :, 3]) / 2
    gaps = np.hypot(np.maximum(dx, 0), np.maximum(dy, 0))
    np.fill_diagonal(gaps, np.inf)
    return gaps


def wall_gaps(world: World) -> np.ndarray:
    p = corners(world)
    return np.minimum.reduce(
        [
            p[..., 0].min(1),
            world.width - p[..., 0].max(1),
            p[..., 1].min(1),
            world.length - p[..., 1].max(1),
        ]
    )


@pytest.fixture(scope="module")
def seed_one() -> World:
    return World.generate(seed=1)


# -- determinism -----------------------------------------------------------------------


def test_same_seed_gives_byte_identical_json(default_world):
    assert World.generate(seed=0).to_json() == default_world.to_json()
    assert World.generate(seed=0) == default_world


def test_different_seeds_give_different_worlds(default_world, seed_one):
    assert seed_one.to_json() != default_world.to_json()
    assert seed_one.boxes != default_world.boxes
    assert seed_one.world_id != default_world.world_id


def test_rotated_generation_is_deterministic_too(rotated_world):
    assert World.generate(seed=3, rotated=True).to_json() == rotated_world.to_json()
    assert World.generate(seed=3).to_json() != rotated_world.to_json()


def test_generated_world_survives_a_json_round_trip(rotated_world):
    assert World.from_json(rotated_world.to_json()).to_json() == rotated_world.to_json()


# -- SPEC section 2 --------------------------------------------------------------------


@pytest.fixture(params=["default_world", "seed_one", "rotated_world"])
def arena(request) -> World:
    return request.getfixturevalue(request.param)


def test_arena_is_20_by_100_m(arena):
    assert (arena.width, arena.length) == (20.0, 100.0)


def test_between_120_and_180_boxes(arena):
    assert 120 <= len(arena.boxes) <= 180


def test_box_sides_between_0_3_and_1_5_m(arena):
    sides = np.array([(b.w, b.h) for b in arena.boxes])
    assert sides.min() >= 0.3 and sides.max() <= 1.5
    assert sides.max() - sides.min() > 0.8  # genuinely various sizes


def test_boxes_are_axis_aligned_by_default(default_world, seed_one):
    for world in (default_world, seed_one):
        assert all(b.yaw == 0.0 for b in world.boxes)


def test_rotated_option_turns_the_boxes(rotated_world):
    yaws = np.array([b.yaw for b in rotated_world.boxes])
    assert np.count_nonzero(yaws) > 0.9 * len(yaws)
    assert np.ptp(yaws) > 1.0


def test_every_pair_of_boxes_is_at_least_1_m_apart(arena):
    gaps = pairwise_gaps(arena)
    assert gaps.min() >= 1.0 - 1e-9


def test_axis_aligned_gaps_agree_with_the_rectangle_formula(default_world):
    np.testing.assert_allclose(
        pairwise_gaps(default_world), axis_aligned_gaps(default_world), rtol=0, atol=1e-9
    )


def test_every_box_is_at_least_1_m_from_the_walls(arena):
    assert wall_gaps(arena).min() >= 1.0 - 1e-9


def test_every_box_has_a_box_or_wall_within_5_m(arena):
    nearest = np.minimum(pairwise_gaps(arena).min(axis=1), wall_gaps(arena))
    assert nearest.max() <= 5.0 + 1e-9


def test_boxes_spread_over_the_whole_arena(arena):
    ys = np.array([b.y for b in arena.boxes])
    xs = np.array([b.x for b in arena.boxes])
    assert ys.min() < 10 and ys.max() > 90
    assert xs.min() < 4 and xs.max() > 16


def test_ten_start_zones_the_first_south_centre(arena):
    zones = arena.start_zones
    assert len(zones) == 10
    first = zones[0]
    assert first.x == pytest.approx(arena.width / 2)
    assert first.y < 5.0
    assert all(z.r == pytest.approx(1.0) for z in zones)
    ys = np.array([z.y for z in zones])
    assert ys.max() - ys.min() > 0.5 * arena.length  # spread over the arena
    assert len({(z.x, z.y) for z in zones}) == 10


def test_start_zones_are_box_free_and_inside_the_arena(arena):
    for zone in arena.start_zones:
        assert zone.r <= zone.x <= arena.width - zone.r
        assert zone.r <= zone.y <= arena.length - zone.r
        clearance = arena.clearance(np.array([[zone.x, zone.y]]))[0]
        assert clearance > zone.r  # the whole disk is free


def test_a_robot_fits_anywhere_in_a_start_zone(arena):
    rng = np.random.default_rng(0)
    for zone in arena.start_zones:
        angle, radius = rng.uniform(0, 2 * math.pi, 50), zone.r * np.sqrt(rng.random(50))
        points = np.column_stack([zone.x + radius * np.cos(angle), zone.y + radius * np.sin(angle)])
        assert arena.clearance(points).min() > 0.30


def test_options_change_the_arena():
    small = World.generate(seed=0, width_m=10.0, length_m=30.0, n_boxes=20, n_zones=3)
    assert (small.width, small.length) == (10.0, 30.0)
    assert len(small.boxes) == 20
    assert len(small.start_zones) == 3


def test_impossible_arena_is_a_world_error_not_a_hang():
    with pytest.raises(WorldError, match="could place only"):
        World.generate(seed=0, width_m=10.0, length_m=10.0, n_boxes=500, max_attempts=2000)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"min_side_m": 2.0, "max_side_m": 1.0},
        {"width_m": -1.0},
        {"n_zones": 0},
        {"n_boxes": -3},
    ],
)
def test_arena_config_rejects_bad_values(kwargs):
    with pytest.raises(ValueError, match="ArenaConfig"):
        ArenaConfig(**kwargs)
