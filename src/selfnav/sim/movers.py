"""Moving obstacles: people (discs) and boxes at constant velocities, bouncing off walls.

Movers live in time. They advance one control loop (:data:`LOOP_S`, 32 ms, the
robot's own loop) at a time: a mover whose next position would overlap a wall or a
box turns back along x, or along y, or both (the first of these that is free),
which is a mirror bounce off the axis-aligned walls. Within a loop a mover moves in
a straight line at its speed. Movers pass through one another and take no notice
of the robot. Their start is fixed by the world (:class:`~selfnav.sim.shapes.Mover`,
or :func:`scatter` from a seed), so a run with movers is as reproducible as one
without.

The lidar sees each mover where it is at scan time (:class:`MoverLidar`, exact
ray casting on discs and boxes, before any noise model). The swept collision check
(:func:`first_mover_contact`) samples the move at times close enough that the robot
bumper and every mover together move at most :data:`MOVER_STEP_M` between two
samples, and counts a sample within half that as contact. What that guarantees:
the distance between bumper and mover changes by at most the relative motion, so a
contact anywhere along the move is within ``MOVER_STEP_M / 2`` of a sample and is
never missed; the robot is stopped at the sample before, at most
``1.5 * MOVER_STEP_M`` short of the true contact (a near miss closer than
``MOVER_STEP_M / 2`` counts as a contact).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from selfnav.frames import Pose
from selfnav.sim.collision import (
    CIRCLE,
    _rectangle,
    clearance,
    polygon_gap,
    rectangle_clearance,
)
from selfnav.sim.geometry import point_polygon_distance
from selfnav.sim.kinematics import advance_xyyaw
from selfnav.sim.lidar import Lidar, LidarConfig, cast_scan_grid, cast_scans
from selfnav.sim.obstacles import Obstacles, box_polygons
from selfnav.sim.shapes import MOVER_SHAPES, Mover, WorldError
from selfnav.sim.world import World

#: One mover time step: the robot's control loop, seconds.
LOOP_S = 0.032
#: Largest joint motion of bumper and movers between two collision samples, metres.
MOVER_STEP_M = 0.004
#: Kinds as the kernels number them.
DISC, BOX = 0, 1


def mover_table(movers: tuple[Mover, ...]) -> NDArray[np.float64]:
    """Movers as rows ``[kind, x, y, half_x, half_y, vx, vy]`` (m, 7) for the kernels."""
    rows = [
        [DISC if m.shape == "disc" else BOX, m.x, m.y, *m.half_size, m.vx, m.vy] for m in movers
    ]
    return np.array(rows, dtype=np.float64).reshape(-1, 7)


@njit(cache=True)
def _static_gap(kind, x, y, hx, hy, polygons, centres, radii):  # pragma: no cover - compiled
    """Distance from a mover to the nearest wall or box; <= 0 when they overlap."""
    if kind == DISC:
        return clearance(x, y, polygons, centres, radii) - hx
    return rectangle_clearance(x, y, 0.0, hx, hy, polygons, centres, radii)


@njit(cache=True)
def advance_movers(table, loops, dt, polygons, centres, radii):  # pragma: no cover - compiled
    """Positions (loops + 1, m, 2) over ``loops`` steps of ``dt``; velocities updated in
    ``table`` by the bounces. Each mover is checked only against the obstacles within
    its reach over all the steps, and not at all for as many steps as its gap to them
    lets it go without touching (neither changes a position: the checks skipped would
    all have passed)."""
    m = table.shape[0]
    path = np.empty((loops + 1, m, 2))
    for k in range(m):
        kind, x, y, hx, hy = table[k, 0], table[k, 1], table[k, 2], table[k, 3], table[k, 4]
        reach = math.hypot(table[k, 5], table[k, 6]) * dt * loops + math.hypot(hx, hy) + 1e-6
        near = np.empty(polygons.shape[0], dtype=np.bool_)
        for q in range(polygons.shape[0]):
            near[q] = math.hypot(centres[q, 0] - x, centres[q, 1] - y) - radii[q] <= reach
        P, C, R = polygons[near], centres[near], radii[near]
        path[0, k, 0], path[0, k, 1] = x, y
        stride = math.hypot(table[k, 5], table[k, 6]) * dt
        free = 0
        for step in range(loops):
            x, y, vx, vy = table[k, 1], table[k, 2], table[k, 5], table[k, 6]
            if free == 0 and stride > 0.0:
                # Steps that cannot reach anything: fewer than gap / stride of them.
                free = max(0, int(_static_gap(kind, x, y, hx, hy, P, C, R) / stride) - 1)
            if free > 0 or stride == 0.0:
                free = max(0, free - 1)
                table[k, 1], table[k, 2] = x + vx * dt, y + vy * dt
                path[step + 1, k, 0], path[step + 1, k, 1] = table[k, 1], table[k, 2]
                continue
            moved = False
            for sx, sy in ((1.0, 1.0), (-1.0, 1.0), (1.0, -1.0), (-1.0, -1.0)):
                nx, ny = x + sx * vx * dt, y + sy * vy * dt
                if _static_gap(kind, nx, ny, hx, hy, P, C, R) > 0.0:
                    table[k, 1], table[k, 2], table[k, 5], table[k, 6] = nx, ny, sx * vx, sy * vy
                    moved = True
                    break
            if not moved:  # boxed in for this step: stay, and turn round
                table[k, 5], table[k, 6] = -vx, -vy
            path[step + 1, k, 0], path[step + 1, k, 1] = table[k, 1], table[k, 2]
    return path


@njit(cache=True)
def _box(x, y, hx, hy):  # pragma: no cover - compiled
    out = np.empty((4, 2))
    out[0, 0], out[0, 1] = x - hx, y - hy
    out[1, 0], out[1, 1] = x + hx, y - hy
    out[2, 0], out[2, 1] = x + hx, y + hy
    out[3, 0], out[3, 1] = x - hx, y + hy
    return out


@njit(cache=True)
def _gap(x, y, yaw, bumper, kind, mx, my, hx, hy):  # pragma: no cover - compiled
    """Distance between the bumper at a pose and one mover; 0 when they overlap."""
    if bumper[0] == CIRCLE:
        if kind == DISC:
            return max(0.0, math.hypot(x - mx, y - my) - hx - bumper[1])
        dx, dy = max(abs(x - mx) - hx, 0.0), max(abs(y - my) - hy, 0.0)
        return max(0.0, math.hypot(dx, dy) - bumper[1])
    rect = _rectangle(x, y, yaw, bumper[2], bumper[3])
    if kind == DISC:
        return max(0.0, point_polygon_distance(mx, my, rect) - hx)
    return polygon_gap(rect, _box(mx, my, hx, hy))


@njit(cache=True)
def first_mover_contact(
    x, y, yaw, linear, angular, upto, bumper, table, path
):  # pragma: no cover - compiled
    """First fraction (0..upto) of the move at which the bumper (conservatively) touches
    a mover whose positions over the move's loops are ``path`` (loops + 1, m, 2); -1.0
    if it never does. The robot drives its arc at a steady pace over the loops."""
    loops = path.shape[0] - 1
    extent = 0.0 if bumper[0] == CIRCLE else math.hypot(bumper[2], bumper[3])
    robot = (linear + abs(angular) * extent) / loops
    fastest = 0.0
    for k in range(table.shape[0]):
        fastest = max(fastest, math.hypot(table[k, 5], table[k, 6]) * LOOP_S)
    sub = max(1, int(math.ceil((robot + fastest) / MOVER_STEP_M)))
    samples = loops * sub
    # Only movers that can come within reach of the robot over the whole move.
    body = bumper[1] if bumper[0] == CIRCLE else extent
    near = np.zeros(table.shape[0], dtype=np.bool_)
    for k in range(table.shape[0]):
        travel = math.hypot(table[k, 5], table[k, 6]) * LOOP_S * loops
        reach = linear + travel + math.hypot(table[k, 3], table[k, 4]) + body + MOVER_STEP_M
        near[k] = math.hypot(path[0, k, 0] - x, path[0, k, 1] - y) <= reach
    active = np.flatnonzero(near)
    if active.size == 0:
        return -1.0
    previous = 0.0
    for n in range(samples + 1):
        f = n / samples
        if f > upto:
            return -1.0
        step = min(n // sub, loops - 1)
        a = (n - step * sub) / sub
        px, py, pyaw = advance_xyyaw(x, y, yaw, linear, angular, f)
        for k in active:
            mx = path[step, k, 0] + a * (path[step + 1, k, 0] - path[step, k, 0])
            my = path[step, k, 1] + a * (path[step + 1, k, 1] - path[step, k, 1])
            g = _gap(px, py, pyaw, bumper, table[k, 0], mx, my, table[k, 3], table[k, 4])
            if g <= 0.5 * MOVER_STEP_M:
                return previous
        previous = f
    return -1.0


@njit(cache=True)
def overlay_ranges(
    out, x, y, yaw, cos_b, sin_b, max_range, min_range, table
):  # pragma: no cover - compiled
    """Lower REP 117 ranges ``out`` where a beam from (x, y, yaw) meets a mover first."""
    c0, s0 = math.cos(yaw), math.sin(yaw)
    for k in range(table.shape[0]):
        kind, mx, my, hx, hy = table[k, 0], table[k, 1], table[k, 2], table[k, 3], table[k, 4]
        if math.hypot(mx - x, my - y) - math.hypot(hx, hy) > max_range:
            continue
        for i in range(out.shape[0]):
            dx = c0 * cos_b[i] - s0 * sin_b[i]
            dy = s0 * cos_b[i] + c0 * sin_b[i]
            t = math.inf
            if kind == DISC:
                wx, wy = mx - x, my - y
                b = wx * dx + wy * dy
                disc = b * b - (wx * wx + wy * wy - hx * hx)
                if disc >= 0.0:
                    t = b - math.sqrt(disc)
                    if t < 0.0:
                        t = 0.0 if b + math.sqrt(disc) >= 0.0 else math.inf
            else:
                lo, hi = -math.inf, math.inf
                for o, d, h in ((x - mx, dx, hx), (y - my, dy, hy)):
                    if abs(d) < 1e-15:
                        if abs(o) > h:
                            lo = math.inf
                    else:
                        t1, t2 = (-h - o) / d, (h - o) / d
                        lo, hi = max(lo, min(t1, t2)), min(hi, max(t1, t2))
                if lo <= hi and hi >= 0.0:
                    t = max(lo, 0.0)
            if t > max_range or out[i] == -math.inf:
                continue
            if t < min_range:
                out[i] = -math.inf
            elif t < out[i]:
                out[i] = t


class MoverField:
    """The movers of one world over time: where they are now, and how they move.

    Args:
        movers: the world's movers, at time 0.
        obstacles: the world's walls and boxes they bounce off.
    """

    def __init__(self, movers: tuple[Mover, ...], obstacles: Obstacles) -> None:
        self.movers = tuple(movers)
        self.obstacles = obstacles
        self.restart()

    def restart(self) -> None:
        """Back to time 0."""
        self.table = mover_table(self.movers)
        self.time_s = 0.0

    def advance(self, loops: int) -> NDArray[np.float64]:
        """Move on ``loops`` control loops; returns the positions (loops + 1, m, 2)."""
        o = self.obstacles
        path = advance_movers(self.table, int(loops), LOOP_S, o.polygons, o.centres, o.radii)
        self.time_s += loops * LOOP_S
        return path

    def sweep(
        self,
        start: Pose,
        linear: float,
        angular: float,
        upto: float,
        bumper: NDArray[np.float64],
        loops: int,
    ) -> float:
        """Move on one decision (``loops`` control loops) while the robot drives the arc
        ``linear``, ``angular`` from ``start``; the fraction of the arc (<= ``upto``) at
        which it first touches a mover, or -1.0 (:func:`first_mover_contact`)."""
        path = self.advance(loops)
        return float(
            first_mover_contact(
                start.x, start.y, start.yaw, linear, angular, upto, bumper, self.table, path
            )
        )

    def footprints(self) -> tuple[NDArray, NDArray, NDArray]:
        """The movers now as obstacle polygons (discs as the squares around them), their
        bounding-circle centres and radii: what :class:`~selfnav.sim.obstacles.Obstacles`
        holds, for a planner that treats them as standing still."""
        t = self.table
        rows = np.column_stack([t[:, 1], t[:, 2], 2 * t[:, 3], 2 * t[:, 4], np.zeros(len(t))])
        polygons = np.ascontiguousarray(box_polygons(rows))
        return polygons, np.ascontiguousarray(t[:, 1:3]), np.hypot(t[:, 3], t[:, 4])

    def gap(self, x: float, y: float, yaw: float, bumper: NDArray[np.float64]) -> float:
        """Smallest distance from the bumper at a pose to any mover now (inf: none)."""
        t = self.table
        gaps = [_gap(x, y, yaw, bumper, r[0], r[1], r[2], r[3], r[4]) for r in t]
        return min(gaps, default=math.inf)


class MoverLidar(Lidar):
    """A lidar that also sees a :class:`MoverField`'s movers where they are at scan time."""

    def __init__(self, obstacles: Obstacles, config: LidarConfig | None, field: MoverField) -> None:
        super().__init__(obstacles, config)
        self.field = field

    def scan(
        self, x: float, y: float, yaw: float, rng: np.random.Generator | None = None
    ) -> NDArray[np.float64]:
        out = np.empty(self.config.beams)
        cast_scan_grid(float(x), float(y), float(yaw), *self._args(), out)
        self.overlay(out, x, y, yaw)
        return self.add_noise(out, rng)

    def scan_many(
        self, poses: NDArray[np.float64], rng: np.random.Generator | None = None
    ) -> NDArray[np.float64]:
        poses = np.ascontiguousarray(poses, dtype=np.float64)
        if poses.ndim != 2 or poses.shape[1] != 3:
            raise ValueError(f"poses must have shape (n, 3), got {poses.shape}")
        out = np.empty((poses.shape[0], self.config.beams))
        cast_scans(poses, *self._args(), out)
        for row, (x, y, yaw) in zip(out, poses, strict=True):
            self.overlay(row, x, y, yaw)
        return self.add_noise(out, rng)

    def overlay(self, out: NDArray[np.float64], x: float, y: float, yaw: float) -> None:
        """Shorten the ranges ``out`` of a scan from (x, y, yaw) where a mover is nearer."""
        c = self.config
        overlay_ranges(
            out,
            float(x),
            float(y),
            float(yaw),
            self._cos,
            self._sin,
            c.max_range_m,
            c.min_range_m,
            self.field.table,
        )


def lidar_for(obstacles: Obstacles, config: LidarConfig | None, field: MoverField | None) -> Lidar:
    """A plain :class:`Lidar`, or a :class:`MoverLidar` when there are movers."""
    return Lidar(obstacles, config) if field is None else MoverLidar(obstacles, config, field)


#: Defaults of :func:`scatter`: a walking person, a cart.
PERSON_RADIUS_M = 0.25
BOX_SIDE_M = 0.6
SPEED_M_S = 0.8
_ATTEMPTS = 1000


def scatter(
    world: World,
    count: int,
    seed: int = 0,
    speed_m_s: float = SPEED_M_S,
    shape: str = "disc",
) -> World:
    """``world`` with ``count`` movers at seeded free places, each heading a seeded way at
    ``speed_m_s``; ``shape`` is ``disc`` (people), ``box`` or ``mixed`` (alternating).

    Raises:
        ValueError: a bad count, speed or shape, or no free place left for a mover.
    """
    if count < 0:
        raise ValueError(f"movers: count must be >= 0, got {count}")
    if not (math.isfinite(speed_m_s) and speed_m_s >= 0):
        raise ValueError(f"movers: speed must be finite and >= 0 m/s, got {speed_m_s!r}")
    if shape not in (*MOVER_SHAPES, "mixed"):
        raise ValueError(f"movers: shape must be disc, box or mixed, got {shape!r}")
    rng = np.random.default_rng(seed)
    movers: list[Mover] = []
    for i in range(count):
        kind = shape if shape != "mixed" else MOVER_SHAPES[i % 2]
        for _ in range(_ATTEMPTS):
            x, y = rng.uniform(0, world.width), rng.uniform(0, world.length)
            heading = rng.uniform(-math.pi, math.pi)
            vx, vy = speed_m_s * math.cos(heading), speed_m_s * math.sin(heading)
            size = {"r": PERSON_RADIUS_M} if kind == "disc" else {"w": BOX_SIDE_M, "h": BOX_SIDE_M}
            candidate = Mover(kind, round(x, 3), round(y, 3), round(vx, 4), round(vy, 4), **size)
            try:
                dataclasses.replace(world, movers=(candidate,))
            except WorldError:
                continue
            movers.append(candidate)
            break
        else:
            raise ValueError(f"movers: no free place for mover {i} in {_ATTEMPTS} tries")
    return dataclasses.replace(world, movers=world.movers + tuple(movers))
