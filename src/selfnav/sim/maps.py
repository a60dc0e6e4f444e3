"""Worlds from real buildings: ROS ``map_server`` occupancy grids (YAML + PGM/PNG).

A map is read as ROS reads it (``map_server``'s ``trinary``, ``scale`` and ``raw``
modes, ``negate``, ``occupied_thresh`` and ``free_thresh``), and its occupied cells
become boxes. One box per cell would give a building hundreds of thousands of
obstacles, so runs of occupied cells are merged into few axis-aligned rectangles
(:func:`merge_cells`): every occupied cell is covered by exactly one rectangle and
no free cell by any, so the simulator scans and collides with the map's cells
exactly, edge for edge.

Frames: the world frame has its origin at the image's lower-left corner, x along the
image's columns and y up its rows, so the world is ``columns x rows`` cells. Poses a
user reads off the map (the YAML's ``start_zones`` / ``goal`` keys, ``--start`` and
``--goal``) are in the map frame, whose lower-left pixel sits at ``origin`` ``[x,
y, yaw]``; :class:`MapFrame` converts, and the world keeps the origin so a ROS node
can convert back.

Cells neither occupied nor free (``unknown``) are solid by default: a robot should
not plan through space nobody has seen.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import NDArray

from selfnav.sim.shapes import Box, Goal, MapFrame, StartZone, WorldError

MODES = ("trinary", "scale", "raw")
UNKNOWN = ("occupied", "free")
#: Start-zone radius when a start is given as a point, metres.
DEFAULT_START_RADIUS_M = 0.5
#: Goal tolerance when a goal is given as a point, metres.
DEFAULT_GOAL_RADIUS_M = 0.5
#: A small office floor (10 x 24 m, a goal point at its north end) shipped for tests and
#: ``selfnav evaluate --suite``.
SAMPLE_MAP = Path(__file__).with_name("sample_map") / "floor.yaml"
_REQUIRED = ("image", "resolution", "origin", "occupied_thresh", "free_thresh")


@dataclass(frozen=True)
class MapSpec:
    """The fields of a ``map_server`` YAML file, checked.

    Attributes:
        image: the PGM/PNG image, resolved against the YAML's folder.
        resolution: metres per cell (> 0).
        origin: map-frame pose ``(x, y, yaw)`` of the image's lower-left pixel.
        negate: swap the meaning of black and white.
        occupied_thresh: a cell with occupancy probability above it is occupied.
        free_thresh: a cell with occupancy probability below it is free.
        mode: ``trinary``, ``scale`` or ``raw`` (as ``map_server``).
        start_zones: start zones ``(x, y, r)`` in the map frame (an extra key).
        goal: goal ``(x, y, r)`` in the map frame (an extra key), or None.
    """

    image: Path
    resolution: float
    origin: tuple[float, float, float]
    negate: bool = False
    occupied_thresh: float = 0.65
    free_thresh: float = 0.196
    mode: str = "trinary"
    start_zones: tuple[tuple[float, float, float], ...] = ()
    goal: tuple[float, float, float] | None = None

    @property
    def frame(self) -> MapFrame:
        return MapFrame(*self.origin)


def _num(raw: Any, where: str) -> float:
    if isinstance(raw, bool) or not isinstance(raw, (int, float)):
        raise WorldError(f"{where}: expected a number, got {raw!r}")
    if not math.isfinite(raw):
        raise WorldError(f"{where}: must be finite, got {raw!r}")
    return float(raw)


def point(raw: Any, where: str, default_r: float) -> tuple[float, float, float]:
    """``[x, y]`` or ``[x, y, r]`` (or a mapping with ``x``, ``y``, ``r``) as ``(x, y, r)``."""
    if isinstance(raw, dict):
        unknown = set(raw) - {"x", "y", "r"}
        if unknown:
            raise WorldError(f"{where}: unknown field(s) {sorted(unknown)}")
        raw = [raw.get("x"), raw.get("y"), raw.get("r", default_r)]
    if not isinstance(raw, (list, tuple)) or len(raw) not in (2, 3):
        raise WorldError(f"{where}: expected [x, y] or [x, y, r], got {raw!r}")
    x, y = _num(raw[0], f"{where}.x"), _num(raw[1], f"{where}.y")
    r = _num(raw[2], f"{where}.r") if len(raw) == 3 else default_r
    if r <= 0:
        raise WorldError(f"{where}.r: must be > 0, got {r}")
    return x, y, r


def read_spec(path: str | Path) -> MapSpec:
    """Read and check a ``map_server`` YAML file; errors name the field at fault."""
    import yaml

    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise WorldError(f"{path}: cannot read ({exc.strerror})") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise WorldError(f"{path}: not valid YAML ({str(exc).splitlines()[0]})") from None
    try:
        return spec_from_dict(data, path.parent)
    except WorldError as exc:
        raise WorldError(f"{path}: {exc}") from None


def spec_from_dict(data: Any, folder: Path) -> MapSpec:
    """A :class:`MapSpec` from the YAML's mapping; ``image`` is relative to ``folder``."""
    if not isinstance(data, dict):
        raise WorldError(f"a map file must be a YAML mapping, got {type(data).__name__}")
    for name in _REQUIRED:
        if name not in data:
            raise WorldError(f"{name}: missing")
    image = data["image"]
    if not isinstance(image, str) or not image:
        raise WorldError(f"image: expected a file name, got {image!r}")
    resolution = _num(data["resolution"], "resolution")
    if resolution <= 0:
        raise WorldError(f"resolution: must be > 0, got {resolution:g}")
    origin = data["origin"]
    if not isinstance(origin, (list, tuple)) or len(origin) != 3:
        raise WorldError(f"origin: expected [x, y, yaw], got {origin!r}")
    ox, oy, oyaw = (_num(v, f"origin[{i}]") for i, v in enumerate(origin))
    negate = data.get("negate", 0)
    if negate not in (0, 1) or isinstance(negate, float):
        raise WorldError(f"negate: expected 0 or 1, got {negate!r}")
    occupied = _num(data["occupied_thresh"], "occupied_thresh")
    free = _num(data["free_thresh"], "free_thresh")
    if not 0 <= free <= occupied <= 1:
        raise WorldError(
            f"free_thresh, occupied_thresh: need 0 <= free_thresh ({free:g}) <= "
            f"occupied_thresh ({occupied:g}) <= 1"
        )
    mode = data.get("mode", "trinary")
    if mode not in MODES:
        raise WorldError(f"mode: expected one of {', '.join(MODES)}, got {mode!r}")
    zones_raw = data.get("start_zones", [])
    if "start" in data:
        zones_raw = [data["start"], *zones_raw] if isinstance(zones_raw, list) else zones_raw
    if not isinstance(zones_raw, list):
        raise WorldError(f"start_zones: expected a list of [x, y, r], got {zones_raw!r}")
    zones = tuple(
        point(z, f"start_zones[{i}]", DEFAULT_START_RADIUS_M) for i, z in enumerate(zones_raw)
    )
    goal = point(data["goal"], "goal", DEFAULT_GOAL_RADIUS_M) if "goal" in data else None
    return MapSpec(
        image=(folder / image),
        resolution=resolution,
        origin=(ox, oy, oyaw),
        negate=bool(negate),
        occupied_thresh=occupied,
        free_thresh=free,
        mode=mode,
        start_zones=zones,
        goal=goal,
    )


def read_occupancy(spec: MapSpec, unknown: str = "occupied") -> NDArray[np.bool_]:
    """Solid cells ``(rows, columns)`` with row 0 at the *bottom* of the image (world y up).

    Occupancy follows ``map_server``: ``p = (255 - v) / 255`` (``v / 255`` when
    negated); ``trinary`` and ``scale`` call ``p > occupied_thresh`` occupied and
    ``p < free_thresh`` free; ``raw`` reads ``v`` as a percentage (0..100, above it
    unknown). Cells in between are ``unknown``, solid unless ``unknown="free"``.
    Pixels with an alpha channel that are transparent are unknown (as ``map_server``).
    """
    from PIL import Image, UnidentifiedImageError

    if unknown not in UNKNOWN:
        raise ValueError(f"unknown must be one of {', '.join(UNKNOWN)}, got {unknown!r}")
    try:
        with Image.open(spec.image) as img:
            img.load()
            alpha = img.getchannel("A") if "A" in img.getbands() else None
            grey = img.convert("L")
    except FileNotFoundError:
        raise WorldError(f"image: {spec.image} does not exist") from None
    except UnidentifiedImageError:
        raise WorldError(f"image: {spec.image} is not an image Pillow can read") from None
    except (OSError, ValueError) as exc:
        raise WorldError(
            f"image: {spec.image} cannot be read as greyscale ({exc.__class__.__name__}: {exc})"
        ) from None
    v = np.asarray(grey, dtype=np.float64)
    if v.ndim != 2 or v.size == 0:
        raise WorldError(f"image: {spec.image} has no pixels")
    if spec.mode == "raw":
        p = v / 100.0
        known = v <= 100
    else:
        p = v / 255.0 if spec.negate else (255.0 - v) / 255.0
        known = np.ones(v.shape, dtype=bool)
    occupied = known & (p > spec.occupied_thresh)
    free = known & (p < spec.free_thresh)
    if alpha is not None:
        transparent = np.asarray(alpha) == 0
        occupied &= ~transparent
        free &= ~transparent
    solid = occupied | (~free if unknown == "occupied" else np.zeros_like(occupied))
    return np.ascontiguousarray(solid[::-1])


@njit(cache=True)
def _merge(solid):  # pragma: no cover - compiled
    rows, cols = solid.shape
    used = np.zeros((rows, cols), dtype=np.bool_)
    out = np.empty((rows * cols, 4), dtype=np.int64)
    n = 0
    for j in range(rows):
        i = 0
        while i < cols:
            if not solid[j, i] or used[j, i]:
                i += 1
                continue
            i1 = i
            while i1 + 1 < cols and solid[j, i1 + 1] and not used[j, i1 + 1]:
                i1 += 1
            j1 = j
            while j1 + 1 < rows:
                ok = True
                for k in range(i, i1 + 1):
                    if not solid[j1 + 1, k] or used[j1 + 1, k]:
                        ok = False
                        break
                if not ok:
                    break
                j1 += 1
            for jj in range(j, j1 + 1):
                for k in range(i, i1 + 1):
                    used[jj, k] = True
            out[n, 0], out[n, 1], out[n, 2], out[n, 3] = i, j, i1 + 1, j1 + 1
            n += 1
            i = i1 + 1
    return out[:n]


def merge_cells(solid: NDArray[np.bool_]) -> NDArray[np.int64]:
    """Cover the true cells of ``solid`` (rows, columns) with disjoint rectangles.

    Greedy: from each uncovered cell in row order, take the longest run along the
    row, then grow it up while the whole run stays solid and uncovered. Returns
    ``[i0, j0, i1, j1]`` (n, 4): columns ``i0 <= i < i1``, rows ``j0 <= j < j1``.
    Not the minimum cover (that is NP-hard), but walls and furniture become one
    rectangle each.
    """
    solid = np.ascontiguousarray(solid, dtype=np.bool_)
    if solid.ndim != 2:
        raise ValueError(f"solid must be 2-D, got shape {solid.shape}")
    return _merge(solid)


def cells_to_boxes(rects: NDArray[np.int64], resolution: float) -> tuple[Box, ...]:
    """Rectangles of cells as world boxes (metres; the world's origin is cell (0, 0))."""
    r = np.asarray(rects, dtype=np.float64).reshape(-1, 4) * resolution
    return tuple(
        Box((a + c) / 2.0, (b + d) / 2.0, c - a, d - b, 0.0)
        for a, b, c, d in r.tolist()  # plain floats
    )


def world_parts(
    spec: MapSpec,
    starts: Sequence[tuple[float, float, float]] = (),
    goal: tuple[float, float, float] | None = None,
    unknown: str = "occupied",
) -> dict[str, Any]:
    """Everything a :class:`~selfnav.sim.world.World` needs from a map.

    ``starts`` and ``goal`` (map frame) replace the YAML's own when given. Each
    must lie in the image and leave its disc clear of solid cells, else a
    :class:`WorldError` names it.
    """
    solid = read_occupancy(spec, unknown)
    rows, cols = solid.shape
    res = spec.resolution
    frame = spec.frame
    width, length = cols * res, rows * res
    zones_map = tuple(starts) or spec.start_zones
    if not zones_map:
        raise WorldError("start_zones: missing (give --start X,Y[,R] or the YAML key start_zones)")
    goal_map = goal if goal is not None else spec.goal
    zones = []
    for i, (x, y, r) in enumerate(zones_map):
        wx, wy = frame.to_world(x, y)
        _check_disc(solid, res, wx, wy, r, f"start_zones[{i}]", (x, y))
        zones.append(StartZone(wx, wy, r))
    world_goal = None
    if goal_map is not None:
        gx, gy = frame.to_world(goal_map[0], goal_map[1])
        _check_disc(solid, res, gx, gy, 0.0, "goal", goal_map[:2])
        world_goal = Goal(gx, gy, goal_map[2])
    return {
        "width": width,
        "length": length,
        "boxes": cells_to_boxes(merge_cells(solid), res),
        "start_zones": tuple(zones),
        "goal": world_goal,
        "frame": frame,
    }


def _check_disc(solid, res, x, y, r, where, shown) -> None:
    """A disc of radius ``r`` at world (x, y) must lie inside the map and touch no solid cell."""
    rows, cols = solid.shape
    at = f"({shown[0]:g}, {shown[1]:g})"
    if not (r <= x <= cols * res - r and r <= y <= rows * res - r):
        raise WorldError(f"{where}: {at} (radius {r:g} m) lies outside the map")
    i0, i1 = max(0, int((x - r) / res)), min(cols - 1, int((x + r) / res))
    j0, j1 = max(0, int((y - r) / res)), min(rows - 1, int((y + r) / res))
    for j in range(j0, j1 + 1):
        for i in range(i0, i1 + 1):
            if not solid[j, i]:
                continue
            dx = max(i * res - x, 0.0, x - (i + 1) * res)
            dy = max(j * res - y, 0.0, y - (j + 1) * res)
            if math.hypot(dx, dy) < r or (dx == 0 and dy == 0):
                inside = "lies inside" if dx == 0 and dy == 0 else "touches"
                raise WorldError(f"{where}: {at} (radius {r:g} m) {inside} an obstacle of the map")
