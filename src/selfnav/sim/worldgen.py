"""Seeded generator of the paper's arena (its Figure A1), under SPEC section 2's rules.

Boxes are placed by dart throwing: a candidate is kept when it stays at least
``min_gap_m`` from every other box and wall (so the robot can always pass and
the free space stays connected) and clear of the start zones. Boxes with no
neighbour within ``max_neighbour_m`` are dropped and thrown again. Every number
is rounded to the millimetre so a world's JSON is short and exact.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from selfnav.sim.geometry import point_polygon_distance
from selfnav.sim.obstacles import box_polygons
from selfnav.sim.shapes import Box, StartZone, WorldError


@dataclass(frozen=True)
class ArenaConfig:
    """How to build an arena. Defaults reproduce the paper's 20 x 100 m space.

    Attributes:
        width_m: arena size along x (east), metres.
        length_m: arena size along y (north), metres.
        n_boxes: how many boxes to place.
        min_side_m: smallest box side, metres.
        max_side_m: largest box side, metres.
        min_gap_m: smallest edge-to-edge gap between boxes, and to the walls.
        max_neighbour_m: every box has a box or wall within this gap, metres.
        rotated: give boxes random yaws (the paper's are axis-aligned).
        n_walls: how many of the boxes are long wall segments (placed first), 0 in the paper.
        wall_length_m: ``(min, max)`` length of a wall segment, metres.
        wall_thickness_m: thickness of a wall segment, metres.
        n_zones: number of start zones; the first sits south-centre.
        zone_radius_m: start-zone radius, metres.
        zone_margin_m: extra box-free margin around each start zone, metres.
        max_attempts: dart throws before giving up.
    """

    width_m: float = 20.0
    length_m: float = 100.0
    n_boxes: int = 150
    min_side_m: float = 0.3
    max_side_m: float = 1.5
    min_gap_m: float = 1.0
    max_neighbour_m: float = 5.0
    rotated: bool = False
    n_walls: int = 0
    wall_length_m: tuple[float, float] = (3.0, 8.0)
    wall_thickness_m: float = 0.2
    n_zones: int = 10
    zone_radius_m: float = 1.0
    zone_margin_m: float = 0.5
    max_attempts: int = 200_000

    def __post_init__(self) -> None:
        if not (self.width_m > 0 and self.length_m > 0):
            raise ValueError("ArenaConfig: width_m and length_m must be > 0")
        if not 0 < self.min_side_m <= self.max_side_m:
            raise ValueError("ArenaConfig: need 0 < min_side_m <= max_side_m")
        if self.n_boxes < 0 or self.n_zones < 1:
            raise ValueError("ArenaConfig: need n_boxes >= 0 and n_zones >= 1")
        if not 0 <= self.n_walls <= self.n_boxes:
            raise ValueError("ArenaConfig: need 0 <= n_walls <= n_boxes")
        lo, hi = self.wall_length_m
        if not 0 < self.wall_thickness_m <= lo <= hi:
            raise ValueError("ArenaConfig: need 0 < wall_thickness_m <= wall_length_m[0] <= [1]")
        inner = self.width_m - 2 * (self.zone_radius_m + 1.0)
        if inner < 0 or self.length_m < 4 * self.zone_radius_m:
            raise ValueError("ArenaConfig: arena too small for its start zones")


def _start_zones(cfg: ArenaConfig, rng: np.random.Generator) -> list[StartZone]:
    """Zone 0 south-centre; the rest spread northwards at random x."""
    r = cfg.zone_radius_m
    y0 = 2.0 * r
    y_top = max(y0, 0.85 * cfg.length_m)
    zones = [StartZone(cfg.width_m / 2, y0, r)]
    for k in range(1, cfg.n_zones):
        y = y0 + k * (y_top - y0) / max(cfg.n_zones - 1, 1)
        x = rng.uniform(r + 1.0, cfg.width_m - r - 1.0)
        zones.append(StartZone(round(x, 3), round(y, 3), r))
    return zones


def _gaps(candidate: NDArray, others: NDArray) -> NDArray:
    """Edge-to-edge distance from one polygon (4, 2) to each of ``others`` (m, 4, 2)."""
    if len(others) == 0:
        return np.empty(0)

    def vertex_edge(points: NDArray, polys: NDArray) -> NDArray:
        a = polys  # (m, 4, 2)
        e = np.roll(polys, -1, axis=1) - a
        w = points[:, :, None, :] - a[:, None, :, :]  # (m, 4 points, 4 edges, 2)
        t = np.clip((w * e[:, None]).sum(-1) / (e * e).sum(-1)[:, None], 0.0, 1.0)
        d = w - t[..., None] * e[:, None]
        return np.hypot(d[..., 0], d[..., 1]).min(axis=(1, 2))

    cand = np.broadcast_to(candidate, others.shape)
    gaps = np.minimum(vertex_edge(cand, others), vertex_edge(others, cand))
    overlap = np.ones(len(others), dtype=bool)
    for polys in (cand, others):
        for e in range(2):
            edge = polys[:, e + 1] - polys[:, e]
            axis = np.stack([-edge[:, 1], edge[:, 0]], axis=-1)
            p1 = np.einsum("mvk,mk->mv", cand, axis)
            p2 = np.einsum("mvk,mk->mv", others, axis)
            overlap &= (p1.min(1) <= p2.max(1)) & (p2.min(1) <= p1.max(1))
    return np.where(overlap, 0.0, gaps)


def _wall_gap(poly: NDArray, cfg: ArenaConfig) -> float:
    return float(
        min(
            poly[:, 0].min(),
            cfg.width_m - poly[:, 0].max(),
            poly[:, 1].min(),
            cfg.length_m - poly[:, 1].max(),
        )
    )


def arena_layout(
    seed: int = 0, config: ArenaConfig | None = None
) -> tuple[tuple[Box, ...], tuple[StartZone, ...]]:
    """The boxes and start zones of the arena for ``seed`` (``World.generate`` builds the
    world): same seed and config, same world, byte for byte."""
    cfg = config or ArenaConfig()
    rng = np.random.default_rng(seed)
    zones = _start_zones(cfg, rng)
    rows: list[list[float]] = []
    polys = np.empty((0, 4, 2))
    for _ in range(cfg.max_attempts):
        if len(rows) == cfg.n_boxes:
            rows, polys = _drop_lonely(rows, polys, cfg)
            if len(rows) == cfg.n_boxes:
                break
        if len(rows) < cfg.n_walls:
            # A wall segment, along x or y; only drawn when asked, so the paper's arenas
            # keep their random sequence (and bytes).
            long = round(float(rng.uniform(*cfg.wall_length_m)), 3)
            w, h = (
                (long, cfg.wall_thickness_m) if rng.random() < 0.5 else (cfg.wall_thickness_m, long)
            )
        else:
            w, h = (round(float(v), 3) for v in rng.uniform(cfg.min_side_m, cfg.max_side_m, 2))
        yaw = round(float(rng.uniform(0.0, math.pi / 2)), 4) if cfg.rotated else 0.0
        x = round(float(rng.uniform(0.0, cfg.width_m)), 3)
        y = round(float(rng.uniform(0.0, cfg.length_m)), 3)
        poly = box_polygons(np.array([x, y, w, h, yaw]))[0]
        if _wall_gap(poly, cfg) < cfg.min_gap_m:
            continue
        if any(point_polygon_distance(z.x, z.y, poly) < z.r + cfg.zone_margin_m for z in zones):
            continue
        if len(rows) and _gaps(poly, polys).min() < cfg.min_gap_m:
            continue
        rows.append([x, y, w, h, yaw])
        polys = np.concatenate([polys, poly[None]])
    else:
        raise WorldError(
            f"could place only {len(rows)} of {cfg.n_boxes} boxes in {cfg.max_attempts} "
            "attempts: lower n_boxes or min_gap_m, or enlarge the arena"
        )
    return tuple(Box(*r) for r in rows), tuple(zones)


def _drop_lonely(rows: list, polys: NDArray, cfg: ArenaConfig) -> tuple[list, NDArray]:
    """Remove boxes with no box or wall within ``max_neighbour_m``."""
    keep = []
    for i, poly in enumerate(polys):
        others = np.delete(polys, i, axis=0)
        near_wall = _wall_gap(poly, cfg) <= cfg.max_neighbour_m
        keep.append(
            near_wall or (len(others) > 0 and _gaps(poly, others).min() <= cfg.max_neighbour_m)
        )
    mask = np.array(keep, dtype=bool)
    return [r for r, k in zip(rows, mask, strict=True) if k], polys[mask]
