"""The 2-D lidar: exact ray casting against obstacle polygons, and a noise model.

Ranges follow REP 117: ``+inf`` where nothing is within ``max_range_m``, ``-inf``
closer than ``min_range_m``, ``NaN`` for an invalid (dropped) return. Beams are
laid out as in a ``sensor_msgs/LaserScan``: beam ``i`` points at
``angle_min + i * angle_increment`` counter-clockwise from the robot's forward axis.

The caster works edge by edge instead of beam by beam: an edge that faces the
robot and lies within range covers a contiguous run of beams, found from its two
endpoint angles, so each beam is tested only against the few edges in front of it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray

from selfnav.sim.obstacles import Obstacles

_TWO_PI = 2.0 * math.pi
#: Bound on :func:`_cull_atan2`'s error, radians (it is 1.15e-5): every angle it gives
#: is widened by this, so a cull it decides is as exact as one from ``math.atan2``.
_ATAN_BOUND = 5e-5


@dataclass(frozen=True)
class LidarConfig:
    """A planar scanner, by default the Hokuyo URG-04LX as the paper simulated it.

    Attributes:
        beams: number of beams across the field of view.
        fov_deg: field of view, degrees, centred on the robot's forward axis.
        max_range_m: longest range returned; beyond it, ``+inf``.
        min_range_m: shortest range returned; closer, ``-inf``.
        noise: add the URG-04LX accuracy model (off: exact ranges).
        near_sigma_m: 1-sigma range error up to ``near_limit_m`` (datasheet: 10 mm).
        near_limit_m: range below which the error is absolute, metres.
        far_sigma_fraction: 1-sigma range error beyond it, as a fraction of range (1 %).
        dropout_prob: chance that a beam returns ``NaN``.
    """

    beams: int = 667
    fov_deg: float = 240.0
    max_range_m: float = 5.6
    min_range_m: float = 0.02
    noise: bool = False
    near_sigma_m: float = 0.01
    near_limit_m: float = 1.0
    far_sigma_fraction: float = 0.01
    dropout_prob: float = 0.0

    def __post_init__(self) -> None:
        if self.beams < 2:
            raise ValueError(f"LidarConfig.beams must be >= 2, got {self.beams}")
        if not 0 < self.fov_deg < 360:
            raise ValueError(f"LidarConfig.fov_deg must be in (0, 360), got {self.fov_deg}")
        if not 0 <= self.min_range_m < self.max_range_m:
            raise ValueError("LidarConfig needs 0 <= min_range_m < max_range_m")
        if not 0 <= self.dropout_prob <= 1:
            raise ValueError(f"LidarConfig.dropout_prob must be in [0, 1], got {self.dropout_prob}")

    @property
    def angle_min(self) -> float:
        """Angle of beam 0, radians (LaserScan ``angle_min``)."""
        return -math.radians(self.fov_deg) / 2.0

    @property
    def angle_increment(self) -> float:
        """Angle between beams, radians (LaserScan ``angle_increment``)."""
        return math.radians(self.fov_deg) / (self.beams - 1)

    def angles(self) -> NDArray[np.float64]:
        """Every beam's angle, radians, counter-clockwise from forward."""
        return self.angle_min + np.arange(self.beams, dtype=np.float64) * self.angle_increment


@njit(cache=True, error_model="numpy")
def _cast_run(lo, hi, ax, ay, ex, ey, cos_b, sin_b, angle_min, inc, skip, out):  # pragma: no cover
    """Intersect beams whose angles lie in [lo, hi] with the edge a + u e (robot frame).

    A beam already nearer than ``skip`` (a bound below the edge's nearest point) is
    passed over: the edge cannot lower it, so the ranges are those without the skip.
    """
    n = out.shape[0]
    i0 = max(0, int(math.floor((lo - angle_min) / inc)))
    i1 = min(n - 1, int(math.ceil((hi - angle_min) / inc)))
    for i in range(i0, i1 + 1):
        r = out[i]
        if r < skip:
            continue
        dx, dy = cos_b[i], sin_b[i]
        denom = dx * ey - dy * ex
        # Both quotients, then one select: no branch waits on a division (a near-zero
        # denom gives inf or NaN, which the mask drops; hence the numpy error model).
        t = (ax * ey - ay * ex) / denom
        u = (ax * dy - ay * dx) / denom
        hit = (abs(denom) >= 1e-15) & (t > 0.0) & (t < r) & (u >= -1e-12) & (u <= 1.0 + 1e-12)
        out[i] = t if hit else r


@njit(cache=True)
def _cull_atan2(y, x):  # pragma: no cover - compiled
    """``atan2(y, x)`` within ``_ATAN_BOUND``, several times sooner than libm's.

    Only for deciding which beams to test and what to skip; ranges come from the
    exact intersection alone. A degree-9 odd polynomial on [0, 1], by octant.
    """
    ax, ay = abs(x), abs(y)
    big, small = max(ax, ay), min(ax, ay)
    if big == 0.0:
        return 0.0
    a = small / big
    s = a * a
    r = a * (0.9998660 + s * (-0.3302995 + s * (0.1801410 + s * (-0.0851330 + s * 0.0208351))))
    if ay > ax:
        r = 0.5 * math.pi - r
    if x < 0.0:
        r = math.pi - r
    return -r if y < 0.0 else r


@njit(cache=True)
def _wrap_span(span):  # pragma: no cover - compiled
    """``pi - (pi - span) % 2 pi`` for span in (-2 pi, 2 pi), bit for bit, without fmod.

    Both subtractions of 2 pi are exact (Sterbenz), as fmod's result is; adding 2 pi
    to a negative value is what Python's ``%`` does after fmod.
    """
    v = math.pi - span
    if v >= _TWO_PI:
        v -= _TWO_PI
    elif v < 0.0:
        v += _TWO_PI
    return math.pi - v


@njit(cache=True)
def _nearest_on_edge(ax, ay, bx, by):  # pragma: no cover - compiled
    """Distance from the origin to the segment a-b (robot frame), for culling only."""
    ex, ey = bx - ax, by - ay
    length2 = ex * ex + ey * ey
    t = 0.0
    if length2 > 0.0:
        t = min(1.0, max(0.0, -(ax * ex + ay * ey) / length2))
    px, py = ax + t * ex, ay + t * ey
    return math.sqrt(px * px + py * py)


@njit(cache=True)
def _occluded(lo, hi, angle_min, inc, nearest, out):  # pragma: no cover - compiled
    """Whether every beam with angle in [lo, hi] already hit something nearer than ``nearest``."""
    n = out.shape[0]
    i0 = max(0, int(math.floor((lo - angle_min) / inc)))
    i1 = min(n - 1, int(math.ceil((hi - angle_min) / inc)))
    for i in range(i0, i1 + 1):  # noqa: SIM110 (numba compiles no generator in all())
        if out[i] >= nearest:
            return False
    return True


@njit(cache=True)
def _cast_polygon(
    k,
    x,
    y,
    cyaw,
    syaw,
    cos_b,
    sin_b,
    angle_min,
    inc,
    max_range,
    polygons,
    out,
    cull,
):  # pragma: no cover - compiled
    """Lower ``out`` where a beam from (x, y) meets polygon ``k`` (robot frame via cyaw, syaw).

    Each vertex is carried into the robot frame once. With ``cull``, an edge whose
    every beam already hit something nearer than the edge's nearest point is skipped,
    and so is each such beam of a cast edge (neither can lower any range).
    """
    wx, wy = polygons[k, 0, 0] - x, polygons[k, 0, 1] - y
    fx, fy = cyaw * wx + syaw * wy, -syaw * wx + cyaw * wy
    ax, ay = fx, fy
    for e in range(4):
        if e == 3:
            bx, by = fx, fy
        else:
            wx, wy = polygons[k, e + 1, 0] - x, polygons[k, e + 1, 1] - y
            bx, by = cyaw * wx + syaw * wy, -syaw * wx + cyaw * wy
        ex, ey = bx - ax, by - ay
        if ex * ay - ey * ax <= 0.0:  # back face, or seen edge-on
            ax, ay = bx, by
            continue
        nearest = _nearest_on_edge(ax, ay, bx, by)
        if nearest > max_range:
            ax, ay = bx, by
            continue
        lo = _cull_atan2(ay, ax)
        span = _wrap_span(_cull_atan2(by, bx) - lo)
        if span < 0.0:
            lo, span = lo + span, -span
            lo = _wrap_span(lo)
        # Widened by the angles' error bound: a superset of the beams exact angles give.
        lo, span = lo - _ATAN_BOUND, span + 2.0 * _ATAN_BOUND
        if lo < -math.pi:
            lo += _TWO_PI
        skip = nearest - 1e-9 if cull else -math.inf
        if (
            cull
            and _occluded(lo, lo + span, angle_min, inc, skip, out)
            and (
                lo + span <= math.pi
                or _occluded(lo - _TWO_PI, lo + span - _TWO_PI, angle_min, inc, skip, out)
            )
        ):
            ax, ay = bx, by
            continue
        # [lo, lo + span] may pass +pi; its part beyond wraps to the negative side.
        _cast_run(lo, lo + span, ax, ay, ex, ey, cos_b, sin_b, angle_min, inc, skip, out)
        if lo + span > math.pi:
            _cast_run(
                lo - _TWO_PI,
                lo + span - _TWO_PI,
                ax,
                ay,
                ex,
                ey,
                cos_b,
                sin_b,
                angle_min,
                inc,
                skip,
                out,
            )
        ax, ay = bx, by


@njit(cache=True)
def encode(out, max_range, min_range):  # pragma: no cover - compiled
    """REP 117: beyond range ``+inf``, closer than the minimum ``-inf``."""
    for i in range(out.shape[0]):
        if out[i] > max_range:
            out[i] = math.inf
        elif out[i] < min_range:
            out[i] = -math.inf


@njit(cache=True)
def cast_scan(
    x, y, yaw, cos_b, sin_b, angle_min, inc, max_range, min_range, polygons, centres, radii, out
):  # pragma: no cover - compiled
    """Fill ``out`` with exact ranges from pose (x, y, yaw), REP 117 encoded.

    Tests every polygon (each culled by its bounding circle): the reference for
    :func:`cast_scan_grid`, which gives the same ranges bit for bit.
    """
    for i in range(out.shape[0]):
        out[i] = math.inf
    cyaw, syaw = math.cos(yaw), math.sin(yaw)
    for k in range(polygons.shape[0]):
        if math.hypot(centres[k, 0] - x, centres[k, 1] - y) - radii[k] > max_range:
            continue
        _cast_polygon(
            k, x, y, cyaw, syaw, cos_b, sin_b, angle_min, inc, max_range, polygons, out, False
        )
    encode(out, max_range, min_range)


@njit(cache=True)
def grid_candidates(
    x, y, yaw, rear, reach, centres, radii, meta, start, items, firsts
):  # pragma: no cover - compiled
    """Polygons whose bounding circle comes within ``reach`` of (x, y), near ones first.

    Only the grid cells within ``reach`` are visited (any polygon a beam meets within
    range has a point within range, so its bounding box, and so one of its cells,
    lies in the query square). With ``rear`` > 0, a polygon whose bounding circle lies
    wholly within the wedge of half-angle ``rear`` behind the robot (heading ``yaw``),
    where no beam looks, is left out: two dot products instead of its cone's angles.
    Returns the polygon indices, roughly nearest first (by the near side of their
    bounding circles).
    """
    cyaw, syaw = math.cos(yaw), math.sin(yaw)
    # Inward normals of the rear wedge's sides (robot frame): (-sin r, -+cos r).
    sr, cr = math.sin(rear), math.cos(rear)
    x0, y0, cell, cols, rows = meta[0], meta[1], meta[2], int(meta[3]), int(meta[4])
    qi0 = max(0, int(math.floor((x - reach - x0) / cell)))
    qj0 = max(0, int(math.floor((y - reach - y0) / cell)))
    qi1 = min(cols - 1, int(math.floor((x + reach - x0) / cell)))
    qj1 = min(rows - 1, int(math.floor((y + reach - y0) / cell)))
    n_cells = max(0, qi1 - qi0 + 1) * max(0, qj1 - qj0 + 1)
    bound = 0
    for j in range(qj0, qj1 + 1):
        bound += start[j * cols + qi1 + 1] - start[j * cols + qi0] if n_cells else 0
    cand = np.empty(bound, dtype=np.int64)
    near = np.empty(bound)
    m = 0
    for j in range(qj0, qj1 + 1):
        for i in range(qi0, qi1 + 1):
            c = j * cols + i
            for q in range(start[c], start[c + 1]):
                k = items[q]
                # Once per polygon: in the first cell where its span meets the query's.
                first = firsts[q]
                if not ((first & 1 or i == qi0) and (first & 2 or j == qj0)):
                    continue
                dx, dy = centres[k, 0] - x, centres[k, 1] - y
                far = reach + radii[k]
                dd = dx * dx + dy * dy
                if dd > far * far:
                    continue
                if rear > 0.0:
                    u, v = cyaw * dx + syaw * dy, -syaw * dx + cyaw * dy
                    side, off = -sr * u, cr * v
                    inner = radii[k] + 1e-9
                    if side - off >= inner and side + off >= inner:
                        continue
                cand[m] = k
                near[m] = math.sqrt(dd) - radii[k]
                m += 1
    # Near first, by a counting sort on quarter-metre bins: the culls need only a
    # rough order (the ranges do not depend on it), and this is linear in the count.
    bins = int(4.0 * (reach + 1.0)) + 2
    count = np.zeros(bins + 1, dtype=np.int64)
    binned = np.empty(m, dtype=np.int64)
    for a in range(m):
        binned[a] = min(bins - 1, max(0, int(4.0 * (near[a] + 1.0))))
        count[binned[a] + 1] += 1
    for b in range(bins):
        count[b + 1] += count[b]
    order = np.empty(m, dtype=np.int64)
    for a in range(m):
        order[count[binned[a]]] = cand[a]
        count[binned[a]] += 1
    return order


@njit(cache=True)
def cast_candidates(
    x,
    y,
    yaw,
    cand,
    cos_b,
    sin_b,
    angle_min,
    inc,
    fov_lo,
    fov_hi,
    max_range,
    polygons,
    centres,
    radii,
    out,
):  # pragma: no cover - compiled
    """Lower ``out`` (beams whose angles lie in [fov_lo, fov_hi]) by the polygons ``cand``.

    A polygon whose bounding circle's cone holds no beam of [fov_lo, fov_hi], or only
    beams that already hit something nearer than the circle, cannot lower any range
    and is skipped (exact: the ranges are those of casting every polygon).
    """
    cyaw, syaw = math.cos(yaw), math.sin(yaw)
    for k in cand:
        dx, dy = centres[k, 0] - x, centres[k, 1] - y
        d = math.sqrt(dx * dx + dy * dy) - radii[k]
        if d > 0.0:  # the robot is outside the bounding circle: its cone is known
            theta = _cull_atan2(-syaw * dx + cyaw * dy, cyaw * dx + syaw * dy)
            half = math.asin(min(1.0, radii[k] / (d + radii[k]))) + _ATAN_BOUND
            lo, hi = theta - half, theta + half
            # The cone, and its part wrapped past +-pi, against the field of view.
            seen = False
            for shift in (0.0, -_TWO_PI, _TWO_PI):
                a, b = max(lo + shift, fov_lo), min(hi + shift, fov_hi)
                if a <= b and not _occluded(a, b, angle_min, inc, d - 1e-9, out):
                    seen = True
                    break
            if not seen:
                continue
        _cast_polygon(
            k, x, y, cyaw, syaw, cos_b, sin_b, angle_min, inc, max_range, polygons, out, True
        )


@njit(cache=True)
def cast_scan_grid(
    x,
    y,
    yaw,
    cos_b,
    sin_b,
    angle_min,
    inc,
    max_range,
    min_range,
    polygons,
    centres,
    radii,
    meta,
    start,
    items,
    firsts,
    out,
):  # pragma: no cover - compiled
    """:func:`cast_scan` for many obstacles: the same ranges, bit for bit, much sooner.

    Three exact culls, so that a scan's cost follows what the robot can see rather
    than the size of the building: only the polygons of the grid cells within
    ``max_range`` and not wholly behind the robot are candidates
    (:func:`grid_candidates`), cast nearest first, and one that cannot lower any
    range is skipped (:func:`cast_candidates`); so are an edge's beams already nearer
    than the edge. Angles for these decisions come from a fast ``atan2`` and are
    widened by its error bound; the ranges themselves only from exact intersections.
    """
    for i in range(out.shape[0]):
        out[i] = math.inf
    half_fov = -angle_min + inc
    rear = math.pi - half_fov if half_fov > 0.5 * math.pi else 0.0  # a convex wedge only
    cand = grid_candidates(x, y, yaw, rear, max_range, centres, radii, meta, start, items, firsts)
    cast_candidates(
        x,
        y,
        yaw,
        cand,
        cos_b,
        sin_b,
        angle_min,
        inc,
        -half_fov,
        half_fov,
        max_range,
        polygons,
        centres,
        radii,
        out,
    )
    encode(out, max_range, min_range)


@njit(cache=True)
def cast_scans(
    poses,
    cos_b,
    sin_b,
    angle_min,
    inc,
    max_range,
    min_range,
    polygons,
    centres,
    radii,
    meta,
    start,
    items,
    firsts,
    out,
):  # pragma: no cover - compiled
    """:func:`cast_scan_grid` for every row of poses (n, 3) into out (n, beams)."""
    for i in range(poses.shape[0]):
        cast_scan_grid(
            poses[i, 0],
            poses[i, 1],
            poses[i, 2],
            cos_b,
            sin_b,
            angle_min,
            inc,
            max_range,
            min_range,
            polygons,
            centres,
            radii,
            meta,
            start,
            items,
            firsts,
            out[i],
        )


class Lidar:
    """A lidar bound to one world's obstacles: exact scans, optionally with noise."""

    def __init__(self, obstacles: Obstacles, config: LidarConfig | None = None) -> None:
        self.config = config or LidarConfig()
        self.obstacles = obstacles
        angles = self.config.angles()
        self._cos = np.ascontiguousarray(np.cos(angles))
        self._sin = np.ascontiguousarray(np.sin(angles))

    def _args(self) -> tuple:
        c, o = self.config, self.obstacles
        return (
            self._cos,
            self._sin,
            c.angle_min,
            c.angle_increment,
            c.max_range_m,
            c.min_range_m,
            o.polygons,
            o.centres,
            o.radii,
            o.grid.meta,
            o.grid.start,
            o.grid.items,
            o.grid.firsts,
        )

    def kernel_args(self) -> tuple:
        """What :func:`cast_scan_grid` takes after the pose, for loops compiled elsewhere."""
        return self._args()

    def scan(
        self, x: float, y: float, yaw: float, rng: np.random.Generator | None = None
    ) -> NDArray[np.float64]:
        """One scan from a pose; noise is drawn from ``rng`` when the model is on."""
        out = np.empty(self.config.beams)
        cast_scan_grid(float(x), float(y), float(yaw), *self._args(), out)
        return self.add_noise(out, rng)

    def scan_many(
        self, poses: NDArray[np.float64], rng: np.random.Generator | None = None
    ) -> NDArray[np.float64]:
        """Scans (n, beams) from poses (n, 3) ``[x, y, yaw]`` in one compiled call."""
        return self.add_noise(self.cast_many(poses), rng)

    def cast_many(
        self, poses: NDArray[np.float64], out: NDArray[np.float64] | None = None
    ) -> NDArray[np.float64]:
        """Exact scans (n, beams), no noise, into ``out`` if given: each row what
        :meth:`scan` casts from its pose (runs driven together add each run's noise from
        its own generator)."""
        poses = np.ascontiguousarray(poses, dtype=np.float64)
        if poses.ndim != 2 or poses.shape[1] != 3:
            raise ValueError(f"poses must have shape (n, 3), got {poses.shape}")
        if out is None:
            out = np.empty((poses.shape[0], self.config.beams))
        cast_scans(poses, *self._args(), out)
        return out

    def add_noise(
        self, ranges: NDArray[np.float64], rng: np.random.Generator | None
    ) -> NDArray[np.float64]:
        """Apply the accuracy and dropout model in place (no-op when it is off)."""
        c = self.config
        if not c.noise and c.dropout_prob == 0:
            return ranges
        if rng is None:
            raise ValueError("a lidar with noise or dropouts needs a numpy Generator (rng)")
        if c.noise:
            finite = np.isfinite(ranges)
            r = ranges[finite]
            sigma = np.where(r <= c.near_limit_m, c.near_sigma_m, c.far_sigma_fraction * r)
            r = r + rng.normal(0.0, 1.0, size=r.shape) * sigma
            r = np.where(r > c.max_range_m, np.inf, np.where(r < c.min_range_m, -np.inf, r))
            ranges[finite] = r
        if c.dropout_prob > 0:
            ranges[rng.random(ranges.shape) < c.dropout_prob] = np.nan
        return ranges
