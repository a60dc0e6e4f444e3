"""The parts a world is made of: boxes, start zones, a goal, the frame of the map it
came from, and the error a bad one raises.

They sit below both the world model and its generator, which build worlds from them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any


class WorldError(ValueError):
    """A world description that is malformed or physically impossible."""


@dataclass(frozen=True)
class Box:
    """A box obstacle: centre (m), size along its own x and y (m), yaw (rad)."""

    x: float
    y: float
    w: float
    h: float
    yaw: float = 0.0

    def as_row(self) -> list[float]:
        """``[x, y, w, h, yaw]``."""
        return [self.x, self.y, self.w, self.h, self.yaw]


@dataclass(frozen=True)
class StartZone:
    """A circular, box-free zone a reset may put the robot in: centre and radius, m."""

    x: float
    y: float
    r: float


@dataclass(frozen=True)
class Goal:
    """A goal point (m) and the tolerance (m) within which the robot has reached it."""

    x: float
    y: float
    r: float


@dataclass(frozen=True)
class MapFrame:
    """Where a world built from a map sits in that map's frame.

    ``(x, y, yaw)`` is the map-frame pose of the world's origin (the map image's
    lower-left pixel, as ``map_server``'s ``origin``). Worlds are axis-aligned in
    their own frame; this is how a pose a user reads off the map (in rviz, say)
    becomes a world pose and back.
    """

    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0

    def to_world(self, mx: float, my: float) -> tuple[float, float]:
        """A map-frame point in the world frame."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        dx, dy = mx - self.x, my - self.y
        return c * dx + s * dy, -s * dx + c * dy

    def to_map(self, wx: float, wy: float) -> tuple[float, float]:
        """A world-frame point in the map frame."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return self.x + c * wx - s * wy, self.y + s * wx + c * wy


def number(raw: Any, where: str) -> float:
    if isinstance(raw, bool) or not isinstance(raw, (int, float)):
        raise WorldError(f"{where}: expected a number, got {raw!r}")
    try:
        value = float(raw)
    except OverflowError:  # a JSON integer beyond the float range
        value = math.inf
    if not math.isfinite(value):
        raise WorldError(f"{where}: must be finite, got {raw!r}")
    return value


def record(raw: Any, where: str, fields: tuple[str, ...], optional: dict[str, float]) -> dict:
    if not isinstance(raw, dict):
        raise WorldError(f"{where}: expected an object, got {type(raw).__name__}")
    unknown = set(raw) - set(fields) - set(optional)
    if unknown:
        raise WorldError(f"{where}: unknown field(s) {sorted(unknown)}")
    values = {}
    for name in fields:
        if name not in raw:
            raise WorldError(f"{where}.{name}: missing")
        values[name] = number(raw[name], f"{where}.{name}")
    for name, default in optional.items():
        values[name] = number(raw.get(name, default), f"{where}.{name}")
    return values


#: Mover shapes: a person (a disc) or a box (a cart, a robot), axis-aligned.
MOVER_SHAPES = ("disc", "box")


@dataclass(frozen=True)
class Mover:
    """An obstacle moving at a constant velocity that bounces off walls and boxes.

    ``(x, y)`` is its centre at time 0 (m), ``(vx, vy)`` its velocity (m/s). A
    ``disc`` (a person) has radius ``r``; a ``box`` is ``w`` by ``h`` and stays
    axis-aligned. See :mod:`selfnav.sim.movers` for how it moves.
    """

    shape: str
    x: float
    y: float
    vx: float
    vy: float
    r: float = 0.0
    w: float = 0.0
    h: float = 0.0

    @property
    def half_size(self) -> tuple[float, float]:
        """Half extents along x and y, metres (a disc's are its radius)."""
        if self.shape == "disc":
            return self.r, self.r
        return self.w / 2.0, self.h / 2.0
