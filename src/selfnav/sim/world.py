"""The world model: a walled rectangular arena, boxes, start zones, optionally a goal.

Worlds round-trip through JSON; loading validates every field and names the one at
fault. A world with only the paper's parts (size, boxes, start zones) is written as
``selfnav-world/1``, byte for byte as before, so its ``world_id`` never changes; one
with a goal point, a map frame (built from a building's map, :mod:`selfnav.sim.maps`),
a layout kind or moving obstacles (:mod:`selfnav.sim.movers`) is written as
``selfnav-world/2``, which adds those optional keys.
Both formats are read. The paper's arena comes from
:func:`selfnav.sim.worldgen.arena_layout` (``World.generate``).
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from selfnav import atomic
from selfnav.frames import Pose
from selfnav.sim import maps
from selfnav.sim.collision import as_points, clearance_many
from selfnav.sim.geometry import point_polygon_distance
from selfnav.sim.obstacles import Obstacles, box_polygons
from selfnav.sim.shapes import (
    MOVER_SHAPES,
    Box,
    Goal,
    MapFrame,
    Mover,
    StartZone,
    WorldError,
    number,
    record,
)
from selfnav.sim.worldgen import ArenaConfig, arena_layout

#: The paper's format: size, boxes, start zones.
FORMAT = "selfnav-world/1"
#: Adds the optional ``goal``, ``map_frame``, ``kind`` and ``movers``.
FORMAT_V2 = "selfnav-world/2"
FORMATS = (FORMAT, FORMAT_V2)
_V1_KEYS = {"format", "width", "length", "boxes", "start_zones"}
_V2_KEYS = _V1_KEYS | {"goal", "map_frame", "kind", "movers"}
#: The fields of each mover shape in a world file.
_MOVER_FIELDS = {"disc": ("x", "y", "r", "vx", "vy"), "box": ("x", "y", "w", "h", "vx", "vy")}
_TOL = 1e-9


@dataclass(frozen=True)
class World:
    """A walled ``width`` (x) by ``length`` (y) arena in metres, with boxes and start zones.

    The first start zone is the initial one. Built worlds are always valid:
    the constructor runs the same checks as loading.

    Attributes:
        width, length: arena size along x (east) and y (north), metres.
        boxes: the obstacles.
        start_zones: where resets put the robot; the first is the initial one.
        goal: a goal point and its tolerance, or None (the goal is then a bearing,
            reached at the far wall, as in the paper).
        frame: for a world built from a map, where it sits in the map's frame.
        kind: the layout it was generated as (``office``, ``maze``, ...), or None.
        movers: obstacles moving at constant velocities, at time 0 (none by default);
            each starts clear of every box, wall and start zone.
    """

    width: float
    length: float
    boxes: tuple[Box, ...] = ()
    start_zones: tuple[StartZone, ...] = field(default_factory=tuple)
    goal: Goal | None = None
    frame: MapFrame | None = None
    kind: str | None = None
    movers: tuple[Mover, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "boxes", tuple(self.boxes))
        object.__setattr__(self, "start_zones", tuple(self.start_zones))
        object.__setattr__(self, "movers", tuple(self.movers))
        self._validate()
        # Plain floats everywhere, so a world typed with ints (or numpy scalars) serialises
        # to the same canonical bytes as the equal world typed with floats.
        object.__setattr__(self, "width", float(self.width))
        object.__setattr__(self, "length", float(self.length))
        object.__setattr__(
            self, "boxes", tuple(Box(*(float(v) for v in b.as_row())) for b in self.boxes)
        )
        object.__setattr__(
            self,
            "start_zones",
            tuple(StartZone(float(z.x), float(z.y), float(z.r)) for z in self.start_zones),
        )
        if self.goal is not None:
            g = self.goal
            object.__setattr__(self, "goal", Goal(float(g.x), float(g.y), float(g.r)))
        if self.frame is not None:
            f = self.frame
            object.__setattr__(self, "frame", MapFrame(float(f.x), float(f.y), float(f.yaw)))
        object.__setattr__(
            self,
            "movers",
            tuple(
                Mover(
                    m.shape, *(float(getattr(m, k)) for k in ("x", "y", "vx", "vy", "r", "w", "h"))
                )
                for m in self.movers
            ),
        )

    # -- validation -------------------------------------------------------------
    def _validate(self) -> None:
        for name in ("width", "length"):
            value = number(getattr(self, name), name)
            if value <= 0:
                raise WorldError(f"{name}: must be > 0, got {value}")
        for i, box in enumerate(self.boxes):
            where = f"boxes[{i}]"
            for name in ("x", "y", "w", "h", "yaw"):
                number(getattr(box, name), f"{where}.{name}")
            for name in ("w", "h"):
                if getattr(box, name) <= 0:
                    raise WorldError(f"{where}.{name}: size must be > 0, got {getattr(box, name)}")
            corners = box_polygons(np.array(box.as_row()))[0]
            if (
                corners[:, 0].min() < -_TOL
                or corners[:, 0].max() > self.width + _TOL
                or corners[:, 1].min() < -_TOL
                or corners[:, 1].max() > self.length + _TOL
            ):
                raise WorldError(
                    f"{where}: box at ({box.x}, {box.y}) size {box.w} x {box.h} reaches outside "
                    f"the {self.width} x {self.length} m arena"
                )
        if not self.start_zones:
            raise WorldError("start_zones: at least one start zone is needed")
        polygons = self.obstacles.polygons[: self.obstacles.n_boxes]
        for i, zone in enumerate(self.start_zones):
            where = f"start_zones[{i}]"
            for name in ("x", "y", "r"):
                number(getattr(zone, name), f"{where}.{name}")
            if zone.r <= 0:
                raise WorldError(f"{where}.r: radius must be > 0, got {zone.r}")
            if (
                zone.x - zone.r < -_TOL
                or zone.x + zone.r > self.width + _TOL
                or zone.y - zone.r < -_TOL
                or zone.y + zone.r > self.length + _TOL
            ):
                raise WorldError(f"{where}: zone at ({zone.x}, {zone.y}) reaches outside the arena")
            for k, poly in enumerate(polygons):
                if point_polygon_distance(zone.x, zone.y, poly) < zone.r - _TOL:
                    raise WorldError(f"{where}: zone at ({zone.x}, {zone.y}) overlaps boxes[{k}]")
        self._validate_v2(polygons)

    def _validate_v2(self, polygons: NDArray[np.float64]) -> None:
        if self.goal is not None:
            g = self.goal
            for name in ("x", "y", "r"):
                number(getattr(g, name), f"goal.{name}")
            if g.r <= 0:
                raise WorldError(f"goal.r: tolerance must be > 0, got {g.r}")
            if not (0.0 <= g.x <= self.width and 0.0 <= g.y <= self.length):
                raise WorldError(f"goal: ({g.x}, {g.y}) lies outside the arena")
            for k, poly in enumerate(polygons):
                if point_polygon_distance(g.x, g.y, poly) <= 0.0:
                    raise WorldError(f"goal: ({g.x}, {g.y}) lies inside boxes[{k}]")
        if self.frame is not None:
            for name in ("x", "y", "yaw"):
                number(getattr(self.frame, name), f"map_frame.{name}")
        if self.kind is not None and not (isinstance(self.kind, str) and self.kind):
            raise WorldError(f"kind: expected a non-empty string, got {self.kind!r}")
        for i, mover in enumerate(self.movers):
            self._validate_mover(i, mover)

    def _validate_mover(self, i: int, m: Mover) -> None:
        where = f"movers[{i}]"
        if m.shape not in MOVER_SHAPES:
            raise WorldError(f"{where}.shape: expected one of {MOVER_SHAPES}, got {m.shape!r}")
        for name in _MOVER_FIELDS[m.shape]:
            number(getattr(m, name), f"{where}.{name}")
            if name in ("r", "w", "h") and getattr(m, name) <= 0:
                raise WorldError(f"{where}.{name}: size must be > 0, got {getattr(m, name)}")
        hx, hy = m.half_size
        if m.x - hx < 0 or m.x + hx > self.width or m.y - hy < 0 or m.y + hy > self.length:
            raise WorldError(f"{where}: mover at ({m.x}, {m.y}) reaches outside the arena")
        # The bounding circle must start clear of boxes and start zones, so its first
        # moves and the robot's first reset are well defined.
        reach = math.hypot(hx, hy) if m.shape == "box" else m.r
        if self.clearance(np.array([[m.x, m.y]]))[0] <= reach:
            raise WorldError(f"{where}: mover at ({m.x}, {m.y}) overlaps a box or wall")
        for k, zone in enumerate(self.start_zones):
            if math.hypot(m.x - zone.x, m.y - zone.y) <= zone.r + reach:
                raise WorldError(f"{where}: mover at ({m.x}, {m.y}) overlaps start_zones[{k}]")

    # -- geometry ---------------------------------------------------------------
    @cached_property
    def obstacles(self) -> Obstacles:
        """Boxes and walls as polygons for the lidar and collision kernels."""
        rows = np.array([b.as_row() for b in self.boxes], dtype=np.float64).reshape(-1, 5)
        return Obstacles.from_boxes(rows, self.width, self.length)

    def clearance(self, points: NDArray[np.float64]) -> NDArray[np.float64]:
        """Distance (m) from each point (n, 2) to the nearest box or wall; 0 inside one."""
        o = self.obstacles
        return clearance_many(as_points(points), o.polygons, o.centres, o.radii)

    def is_free(self, pose: Pose | tuple[float, float] | NDArray, radius_m: float = 0.30) -> bool:
        """Whether a robot whose bumper has radius ``radius_m`` fits at ``pose`` untouched."""
        xy = (pose.x, pose.y) if isinstance(pose, Pose) else tuple(np.asarray(pose)[:2])
        x, y = float(xy[0]), float(xy[1])
        inside = 0.0 <= x <= self.width and 0.0 <= y <= self.length
        return bool(inside and self.clearance(np.array([[x, y]]))[0] > radius_m)

    # -- (de)serialisation -------------------------------------------------------
    @property
    def format(self) -> str:
        """``selfnav-world/1`` unless the world uses a part only version 2 has."""
        v2 = self.goal is not None or self.frame is not None or self.kind is not None
        v2 = v2 or bool(self.movers)
        return FORMAT_V2 if v2 else FORMAT

    def to_dict(self) -> dict[str, Any]:
        """The ``selfnav-world/1`` dictionary, or ``/2`` with its optional keys."""
        out: dict[str, Any] = {
            "format": self.format,
            "width": self.width,
            "length": self.length,
            "boxes": [{"x": b.x, "y": b.y, "w": b.w, "h": b.h, "yaw": b.yaw} for b in self.boxes],
            "start_zones": [{"x": z.x, "y": z.y, "r": z.r} for z in self.start_zones],
        }
        if self.goal is not None:
            out["goal"] = {"x": self.goal.x, "y": self.goal.y, "r": self.goal.r}
        if self.frame is not None:
            out["map_frame"] = {"x": self.frame.x, "y": self.frame.y, "yaw": self.frame.yaw}
        if self.kind is not None:
            out["kind"] = self.kind
        if self.movers:
            out["movers"] = [
                {"shape": m.shape, **{k: getattr(m, k) for k in _MOVER_FIELDS[m.shape]}}
                for m in self.movers
            ]
        return out

    @classmethod
    def from_dict(cls, data: Any) -> World:
        """Build and validate a world from a ``selfnav-world/1`` or ``/2`` dictionary."""
        if not isinstance(data, dict):
            raise WorldError(f"a world must be a JSON object, got {type(data).__name__}")
        fmt = data.get("format")
        if fmt not in FORMATS:
            raise WorldError(
                f"format: expected one of {', '.join(map(repr, FORMATS))}, got {fmt!r}"
            )
        unknown = set(data) - (_V1_KEYS if fmt == FORMAT else _V2_KEYS)
        if unknown:
            raise WorldError(f"unknown top-level field(s) {sorted(unknown)}")
        for name in ("width", "length", "boxes", "start_zones"):
            if name not in data:
                raise WorldError(f"{name}: missing")
        for name in ("boxes", "start_zones"):
            if not isinstance(data[name], list):
                raise WorldError(f"{name}: expected a list, got {type(data[name]).__name__}")
        boxes = tuple(
            Box(**record(b, f"boxes[{i}]", ("x", "y", "w", "h"), {"yaw": 0.0}))
            for i, b in enumerate(data["boxes"])
        )
        zones = tuple(
            StartZone(**record(z, f"start_zones[{i}]", ("x", "y", "r"), {}))
            for i, z in enumerate(data["start_zones"])
        )
        goal = frame = kind = None
        if "goal" in data:
            goal = Goal(**record(data["goal"], "goal", ("x", "y", "r"), {}))
        if "map_frame" in data:
            frame = MapFrame(**record(data["map_frame"], "map_frame", ("x", "y", "yaw"), {}))
        if "kind" in data:
            kind = data["kind"]
            if not isinstance(kind, str):
                raise WorldError(f"kind: expected a string, got {kind!r}")
        return cls(
            number(data["width"], "width"),
            number(data["length"], "length"),
            boxes,
            zones,
            goal=goal,
            frame=frame,
            kind=kind,
            movers=_movers(data.get("movers", [])),
        )

    def to_json(self) -> str:
        """Canonical JSON text: the same world always gives the same bytes."""
        return json.dumps(self.to_dict(), indent=1) + "\n"

    @classmethod
    def from_json(cls, text: str, source: str = "<string>") -> World:
        """Parse and validate JSON text; errors name ``source``."""
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise WorldError(
                f"{source}: not valid JSON ({exc.msg} at line {exc.lineno}, column {exc.colno})"
            ) from None
        except RecursionError:
            raise WorldError(f"{source}: JSON nested too deeply to be a world") from None
        try:
            return cls.from_dict(data)
        except WorldError as exc:
            raise WorldError(f"{source}: {exc}") from None

    def save(self, path: str | Path) -> None:
        """Write the world as JSON, atomically (a temporary file, then a rename)."""
        atomic.write_text(path, self.to_json())

    @classmethod
    def load(cls, path: str | Path) -> World:
        """Read and validate a ``selfnav-world/1`` or ``/2`` JSON file."""
        path = Path(path)
        try:
            raw = path.read_bytes()
        except OSError as exc:
            raise WorldError(f"{path}: cannot read ({exc.strerror})") from None
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise WorldError(
                f"{path}: not UTF-8 text (byte {exc.start}); a world file is UTF-8 JSON"
            ) from None
        return cls.from_json(text, source=str(path))

    @property
    def world_id(self) -> str:
        """A short content hash: records carry it so data from two worlds never mix."""
        return hashlib.sha256(self.to_json().encode()).hexdigest()[:16]

    @classmethod
    def generate(cls, seed: int = 0, **options: Any) -> World:
        """The paper's arena, seeded; see :class:`selfnav.sim.worldgen.ArenaConfig` for options."""
        config = ArenaConfig(**options)
        boxes, zones = arena_layout(seed, config)
        return cls(config.width_m, config.length_m, boxes, zones)

    @classmethod
    def from_map(
        cls,
        path: str | Path,
        starts: tuple[tuple[float, float, float], ...] = (),
        goal: tuple[float, float, float] | None = None,
        unknown: str = "occupied",
    ) -> World:
        """A world from a ROS ``map_server`` YAML file (see :mod:`selfnav.sim.maps`).

        ``starts`` and ``goal`` are ``(x, y, r)`` in the map frame and replace the
        YAML's ``start_zones`` and ``goal`` keys when given.
        """
        spec = maps.read_spec(path)
        try:
            parts = maps.world_parts(spec, starts, goal, unknown)
        except WorldError as exc:
            raise WorldError(f"{path}: {exc}") from None
        return cls(**parts)


def _movers(raw: Any) -> tuple[Mover, ...]:
    """The ``movers`` list of a world file, each checked for its shape's fields."""
    if not isinstance(raw, list):
        raise WorldError(f"movers: expected a list, got {type(raw).__name__}")
    out = []
    for i, item in enumerate(raw):
        where = f"movers[{i}]"
        if not isinstance(item, dict):
            raise WorldError(f"{where}: expected an object, got {type(item).__name__}")
        shape = item.get("shape")
        if shape not in _MOVER_FIELDS:
            raise WorldError(f"{where}.shape: expected one of {MOVER_SHAPES}, got {shape!r}")
        rest = {k: v for k, v in item.items() if k != "shape"}
        out.append(Mover(shape, **record(rest, where, _MOVER_FIELDS[shape], {})))
    return tuple(out)
