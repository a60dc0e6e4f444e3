"""Every seeded world kind, in one registry: the paper's box field and its variants, and
built layouts with rooms and walls, each checked passable for the bumper.

``generate(kind, seed)`` builds a :class:`~selfnav.sim.world.World` of one of
:data:`KINDS` (``selfnav world --kind``, ``selfnav evaluate --layouts``,
``SelfTrainConfig.layouts`` and the reports all read this registry):

* box fields (:data:`BOX_FIELDS`), the paper's 20 x 100 m arena generator
  (``World.generate``) with other options: ``arena`` (the paper's), ``rotated``
  (random yaws), ``small-boxes``, ``large-boxes``, ``dense`` and ``walls`` (long
  wall segments);
* built layouts (:data:`BUILT`): ``corridors``, a long north-south corridor with
  doorways into side rooms and fire doors across it; ``office``, a floor of rooms
  on a grid, a door in every wall segment that has one, desks and cabinets inside;
  ``maze``, walls across the goal direction with a gap at one end, and cups open to
  the south between them (local minima for anything that only heads north);
  ``forest``, thin posts, sparse.

Every built layout puts start zone 0 at the south centre and leaves the goal end
(the north wall, as the paper's arena) open. A layout is kept only if
:func:`passable` finds a path for the bumper from start zone 0 to the goal end and
zone 0 is fair; otherwise the next candidate from the same seed is drawn, so a seed
still gives one world, byte for byte. Walls are thin boxes: the lidar and the swept
collision see them as they see any box.

Start zones are **fair** (:mod:`selfnav.sim.starts`): from no pose checked in one is
every sequence of moves doomed to collide, for the default robot. Random resets in
zones that were not once ended 12 % of the office's traverses and 5 % of the
corridors' (BENCHMARKS.md, "Doomed starts"). Besides zone 0 there is one zone in each
band across the goal direction, so starts spread over the course as in the paper's
arena; a band with no fair point (a cramped office) has none.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import NDArray

from selfnav.sim.shapes import Box, StartZone, WorldError
from selfnav.sim.starts import StartCheck
from selfnav.sim.world import World

#: Box-field kinds: ``ArenaConfig`` options by name (``arena`` is the paper's).
BOX_FIELDS: dict[str, dict[str, Any]] = {
    "arena": {},
    "rotated": {"rotated": True},
    "small-boxes": {"min_side_m": 0.2, "max_side_m": 0.6, "n_boxes": 200},
    "large-boxes": {"min_side_m": 1.0, "max_side_m": 2.5, "n_boxes": 100},
    "dense": {"n_boxes": 210},
    "walls": {"n_walls": 14, "n_boxes": 110},
}
#: Built kinds, each with its generator's stream in the seed (``SeedSequence([seed, n])``):
#: fixed numbers, so a kind's worlds never change when kinds are added.
BUILT: dict[str, int] = {"corridors": 1, "office": 2, "maze": 3, "forest": 4}
#: Every world kind: the box fields, then the built layouts.
KINDS: tuple[str, ...] = (*BOX_FIELDS, *BUILT)
#: Robot bumper radius the layouts are made passable for, metres (RobotConfig's default).
BUMPER_RADIUS_M = 0.30
#: Resolution of the passability grid, metres.
PASS_CELL_M = 0.1
#: The goal end: within this distance of the north wall (the simulator's GOAL_MARGIN_M).
GOAL_MARGIN_M = 1.0
#: Thickness of interior walls, metres.
WALL_M = 0.15
#: Radius of the layouts' start zones, metres: zone 0's rim, 1.7 m from the south wall,
#: leaves the robot room to turn away from it.
ZONE_RADIUS_M = 0.3
#: Least distance between two start zones' centres, metres.
ZONE_SPACING_M = 3.0
#: Clearance a zone's centre needs beyond the zone's radius before it is checked: about
#: what the robot's tightest turns (0.95 m radius) sweep. Only a first cut: the check is
#: the labeller's.
TURN_ROOM_M = 0.9
#: Candidate points checked in one band of a layout before it goes without a zone.
_BAND_CHECKS = 20
_ATTEMPTS = 50


@dataclass(frozen=True)
class Passability:
    """Where the bumper's centre can go from start zone 0.

    Attributes:
        reachable: (rows, columns) cells whose centre the robot reaches from start zone 0.
        cell_m: cell size, metres; cell (j, i) has its centre at ((i + .5) c, (j + .5) c).
        to_goal: whether a reachable cell lies in the goal end.
        clearance: (rows, columns) each cell centre's distance to the nearest obstacle, m.
    """

    reachable: NDArray[np.bool_]
    cell_m: float
    to_goal: bool
    clearance: NDArray[np.float64]


@njit(cache=True)
def _flood(free, j0, i0):  # pragma: no cover - compiled
    rows, cols = free.shape
    seen = np.zeros((rows, cols), dtype=np.bool_)
    if not free[j0, i0]:
        return seen
    stack = np.empty((rows * cols, 2), dtype=np.int64)
    stack[0, 0], stack[0, 1] = j0, i0
    seen[j0, i0] = True
    n = 1
    while n > 0:
        n -= 1
        j, i = stack[n, 0], stack[n, 1]
        for dj, di in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            a, b = j + dj, i + di
            if 0 <= a < rows and 0 <= b < cols and free[a, b] and not seen[a, b]:
                seen[a, b] = True
                stack[n, 0], stack[n, 1] = a, b
                n += 1
    return seen


def passable(
    world: World,
    radius_m: float = BUMPER_RADIUS_M,
    cell_m: float = PASS_CELL_M,
    goal_margin_m: float = GOAL_MARGIN_M,
) -> Passability:
    """Flood the free space of a circular bumper from start zone 0's centre.

    A cell is free when its centre has clearance > ``radius_m + cell_m / 2``; every
    point of the segment between two 4-neighbour centres is within ``cell_m / 2`` of
    one of them, so it has clearance > ``radius_m``: a chain of free cells is a path
    the bumper really drives, never a false pass (it may miss a passage narrower than
    the margin). The goal end is ``y >= length - goal_margin_m``, or the goal point's
    tolerance disc when the world has one.
    """
    cols, rows = int(world.width // cell_m), int(world.length // cell_m)
    xs = (np.arange(cols) + 0.5) * cell_m
    ys = (np.arange(rows) + 0.5) * cell_m
    grid = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
    clearance = world.clearance(grid).reshape(rows, cols)
    free = clearance > radius_m + cell_m / 2
    zone = world.start_zones[0]
    seen = _flood(free, min(rows - 1, int(zone.y // cell_m)), min(cols - 1, int(zone.x // cell_m)))
    if world.goal is not None:
        g = world.goal
        gx, gy = np.meshgrid(xs, ys)
        goal = np.hypot(gx - g.x, gy - g.y) <= g.r
    else:
        goal = np.zeros_like(seen)
        goal[ys >= world.length - goal_margin_m] = True
    return Passability(seen, cell_m, bool((seen & goal).any()), clearance)


# -- building blocks --------------------------------------------------------------------


def _r(v: float) -> float:
    return round(float(v), 3)


def wall(x0: float, y0: float, x1: float, y1: float, t: float = WALL_M) -> Box:
    """An axis-aligned wall from (x0, y0) to (x1, y1), ``t`` thick, as a box."""
    # Ends to the millimetre and the centre to a tenth of one, so the box ends where asked.
    x0, x1, y0, y1 = sorted((_r(x0), _r(x1))) + sorted((_r(y0), _r(y1)))
    if y1 - y0 < 1e-12:  # east-west
        return Box(round((x0 + x1) / 2, 4), y0, _r(x1 - x0), t)
    return Box(x0, round((y0 + y1) / 2, 4), t, _r(y1 - y0))


def wall_with_doors(
    a: float, b: float, at: float, doors: list[float], door_m: float, along_x: bool
) -> list[Box]:
    """A wall from ``a`` to ``b`` (along x at y = ``at``, or along y at x = ``at``) with
    a doorway ``door_m`` wide centred on each of ``doors``."""
    cuts = sorted((d - door_m / 2, d + door_m / 2) for d in doors)
    pieces, s = [], a
    for lo, hi in [*cuts, (b, b)]:
        if lo - s > 0.05:
            pieces.append((s, lo))
        s = max(s, hi)
    out = []
    for lo, hi in pieces:
        out.append(wall(lo, at, hi, at) if along_x else wall(at, lo, at, hi))
    return out


def _place(
    rng: np.random.Generator,
    n: int,
    sample: Callable[[np.random.Generator], Box],
    keep: list[Box],
    gap_m: float,
    width: float,
    length: float,
    avoid: list[tuple[float, float, float]],
) -> list[Box]:
    """Dart-throw ``n`` boxes from ``sample`` at least ``gap_m`` from ``keep``, the
    walls and the discs ``avoid``; axis-aligned boxes only (their gap is exact)."""
    placed: list[Box] = []
    others = list(keep)
    for _ in range(200 * max(n, 1)):
        if len(placed) == n:
            break
        b = sample(rng)
        x0, x1, y0, y1 = b.x - b.w / 2, b.x + b.w / 2, b.y - b.h / 2, b.y + b.h / 2
        if x0 < gap_m or y0 < gap_m or x1 > width - gap_m or y1 > length - gap_m:
            continue
        if any(
            math.hypot(max(x0 - cx, 0, cx - x1), max(y0 - cy, 0, cy - y1)) < r
            for cx, cy, r in avoid
        ):
            continue
        if any(_box_gap(b, o) < gap_m for o in others):
            continue
        placed.append(b)
        others.append(b)
    return placed


def _box_gap(a: Box, b: Box) -> float:
    """Edge-to-edge distance between two axis-aligned boxes (0 when they overlap)."""
    dx = max(0.0, abs(a.x - b.x) - (a.w + b.w) / 2)
    dy = max(0.0, abs(a.y - b.y) - (a.h + b.h) / 2)
    return math.hypot(dx, dy)


def _zones(
    probe: World, reach: Passability, rng: np.random.Generator, n_zones: int
) -> tuple[StartZone, ...] | None:
    """Zone 0 (``probe``'s only one) and one zone in each of ``n_zones - 1`` bands across
    the goal direction, so starts spread over the course as in the paper's arena: at a
    random open point zone 0 reaches, :data:`ZONE_SPACING_M` from the others, kept only
    if it is fair (:meth:`StartCheck.fair`). A band with no fair point in
    :data:`_BAND_CHECKS` tries has no zone. None when zone 0 is not fair."""
    first = probe.start_zones[0]
    check = StartCheck(probe)
    if not check.fair(first):
        return None
    j, i = np.nonzero(reach.reachable & (reach.clearance > first.r + TURN_ROOM_M))
    xs, ys = (i + 0.5) * reach.cell_m, (j + 0.5) * reach.cell_m
    zones = [first]
    edges = np.linspace(first.y + ZONE_SPACING_M, probe.length - 3.0, n_zones)
    for lo, hi in itertools.pairwise(edges):
        band = np.flatnonzero((ys >= lo) & (ys < hi))
        checks = 0
        for k in band[rng.permutation(len(band))]:
            x, y = _r(xs[k]), _r(ys[k])
            if any(math.hypot(x - z.x, y - z.y) < ZONE_SPACING_M for z in zones):
                continue
            zone = StartZone(x, y, first.r)
            if check.fair(zone):
                zones.append(zone)
                break
            checks += 1
            if checks == _BAND_CHECKS:
                break
    return tuple(zones)


# -- the kinds --------------------------------------------------------------------------


def _corridors(rng: np.random.Generator) -> tuple[float, float, list[Box]]:
    width, length = 20.0, 60.0
    cw = float(rng.uniform(2.4, 3.2))
    left, right = width / 2 - cw / 2, width / 2 + cw / 2
    y_lo, y_hi = 4.0, length - 4.0
    boxes: list[Box] = []
    # Side rooms between east-west partitions, each with a doorway into the corridor.
    for side_x, x_edge in ((left, 0.0), (right, width)):
        ys = [y_lo]
        while y_hi - ys[-1] > 11.0:
            ys.append(ys[-1] + float(rng.uniform(4.0, 7.0)))
        if y_hi - ys[-1] > 7.0:  # no room shorter than 3.5 m
            ys.append((ys[-1] + y_hi) / 2)
        ys.append(y_hi)
        doors = [float(rng.uniform(a + 1.0, b - 1.0)) for a, b in itertools.pairwise(ys)]
        boxes += wall_with_doors(y_lo, y_hi, side_x, doors, float(rng.uniform(1.0, 1.4)), False)
        for y in ys[1:-1]:
            gap_door = [float(rng.uniform(min(side_x, x_edge) + 1.5, max(side_x, x_edge) - 1.5))]
            boxes += wall_with_doors(
                min(side_x, x_edge), max(side_x, x_edge), y, gap_door, 1.2, True
            )
    # Fire doors across the corridor.
    for y in np.sort(rng.uniform(y_lo + 3.0, y_hi - 3.0, int(rng.integers(2, 5)))):
        boxes += wall_with_doors(left, right, float(y), [width / 2], 1.2, True)
    return width, length, boxes


def _office(rng: np.random.Generator) -> tuple[float, float, list[Box]]:
    width, length = 30.0, 40.0
    room_w, room_h = float(rng.uniform(4.5, 6.5)), float(rng.uniform(4.5, 6.0))
    y0, y1 = 4.0, length - 4.0
    xs = list(np.arange(0.0, width + 1e-9, width / max(1, round(width / room_w))))
    ys = list(np.arange(y0, y1 + 1e-9, (y1 - y0) / max(1, round((y1 - y0) / room_h))))
    boxes: list[Box] = []
    door = 1.0
    for y in ys:  # east-west walls, a door in each room's stretch
        for a, b in itertools.pairwise(xs):
            boxes += wall_with_doors(a, b, float(y), [float(rng.uniform(a + 1, b - 1))], door, True)
    for x in xs[1:-1]:  # north-south walls, a door with probability 0.6
        for a, b in itertools.pairwise(ys):
            doors = [float(rng.uniform(a + 1, b - 1))] if rng.random() < 0.6 else []
            boxes += wall_with_doors(float(a), float(b), float(x), doors, door, False)

    def desk(g: np.random.Generator) -> Box:
        w, h = (float(v) for v in g.uniform(0.4, 1.6, 2))
        return Box(_r(g.uniform(0, width)), _r(g.uniform(y0, y1)), _r(w), _r(h))

    avoid = [(width / 2, 2.0, 2.0)]
    furniture = _place(rng, int(len(xs) * len(ys) * 1.5), desk, boxes, 0.8, width, length, avoid)
    return width, length, boxes + furniture


def _maze(rng: np.random.Generator) -> tuple[float, float, list[Box]]:
    width, length = 20.0, 60.0
    boxes: list[Box] = []
    gap = 1.6
    y = 7.0
    side = int(rng.integers(2))
    while y < length - 6.0:
        # A wall across the goal direction, open at one end.
        if side == 0:
            boxes.append(wall(gap, y, width, y))
        else:
            boxes.append(wall(0.0, y, width - gap, y))
        # A cup open to the south halfway to the next wall: a local minimum.
        cup_w = float(rng.uniform(3.0, 5.0))
        cx = float(rng.uniform(gap + 2.0 + cup_w / 2, width - gap - 2.0 - cup_w / 2))
        cy = y + float(rng.uniform(4.0, 5.0))
        depth = float(rng.uniform(1.5, 2.5))
        boxes.append(wall(cx - cup_w / 2, cy, cx + cup_w / 2, cy))
        boxes.append(wall(cx - cup_w / 2, cy - depth, cx - cup_w / 2, cy))
        boxes.append(wall(cx + cup_w / 2, cy - depth, cx + cup_w / 2, cy))
        y += float(rng.uniform(8.0, 10.0))
        side = 1 - side if rng.random() < 0.7 else side
    return width, length, boxes


def _forest(rng: np.random.Generator) -> tuple[float, float, list[Box]]:
    width, length = 20.0, 60.0

    def post(g: np.random.Generator) -> Box:
        s = _r(g.uniform(0.08, 0.2))
        return Box(_r(g.uniform(0, width)), _r(g.uniform(0, length)), s, s)

    avoid = [(width / 2, 2.0, 2.0)]
    n = int(width * length * 0.12)
    return width, length, _place(rng, n, post, [], 1.0, width, length, avoid)


_BUILDERS: dict[str, Callable[[np.random.Generator], tuple[float, float, list[Box]]]] = {
    "corridors": _corridors,
    "office": _office,
    "maze": _maze,
    "forest": _forest,
}


def check_kinds(kinds: Iterable[str], field: str) -> tuple[str, ...]:
    """``kinds`` as a tuple, or one clear error naming ``field`` and the known kinds."""
    kinds = tuple(kinds)
    unknown = [k for k in kinds if k not in KINDS]
    if unknown:
        expected = ", ".join(KINDS)
        raise ValueError(f"{field}: unknown layout kind {unknown[0]!r}: expected {expected}")
    return kinds


def parse_kinds(text: str, field: str = "--layouts") -> tuple[str, ...]:
    """A comma-separated list of kinds; ``all`` is every kind but the paper's arena."""
    kinds = [k.strip() for k in text.split(",") if k.strip()]
    if kinds == ["all"]:
        return tuple(k for k in KINDS if k != "arena")
    return check_kinds(kinds, field)


def generate(kind: str = "arena", seed: int = 0, n_zones: int = 6, **options: Any) -> World:
    """The world of layout ``kind`` for ``seed``: same kind and seed, same world.

    ``options`` go to :class:`~selfnav.sim.worldgen.ArenaConfig` for the box fields
    (over the kind's own); ``n_zones`` (start zones) applies to the built kinds.
    """
    if kind not in KINDS:
        raise ValueError(f"unknown layout kind {kind!r}: expected one of {', '.join(KINDS)}")
    if kind in BOX_FIELDS:
        return World.generate(seed=seed, **{**BOX_FIELDS[kind], **options})
    if options:
        raise ValueError(f"layout {kind!r} takes no options, got {sorted(options)}")
    root = np.random.SeedSequence([seed, BUILT[kind]])
    for child in root.spawn(_ATTEMPTS):
        rng = np.random.default_rng(child)
        width, length, boxes = _BUILDERS[kind](rng)
        first = StartZone(_r(width / 2), 2.0, ZONE_RADIUS_M)
        probe = World(width, length, tuple(boxes), (first,), kind=kind)
        reach = passable(probe)
        zones = _zones(probe, reach, rng, n_zones) if reach.to_goal else None
        if zones is not None:
            return World(width, length, probe.boxes, zones, kind=kind)
    raise WorldError(f"no passable {kind} layout for seed {seed} in {_ATTEMPTS} attempts")
