"""``sensor_msgs/LaserScan`` in, the simulator's 667-beam scan out.

A real scanner need not match the simulated one: the URG-04LX publishes 683
beams 0.352 deg apart from -2.086 to +2.092 rad, other lidars other layouts.
Every scan is checked, cleaned to REP 117 and resampled (nearest beam in angle)
onto the model's beams, so a real scan and a simulated one take the same path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from selfnav.sim.lidar import LidarConfig


class ScanError(ValueError):
    """A LaserScan that cannot be used; the message says why."""


@dataclass(frozen=True)
class ScanGeometry:
    """The angular layout and range limits of a LaserScan."""

    angle_min: float
    angle_increment: float
    count: int
    range_min: float
    range_max: float

    @property
    def angle_max(self) -> float:
        return self.angle_min + (self.count - 1) * self.angle_increment

    def same_layout(self, other: ScanGeometry, tol: float = 1e-6) -> bool:
        """Whether two scans have the same beams (ranges limits may differ)."""
        return (
            self.count == other.count
            and abs(self.angle_min - other.angle_min) <= tol
            and abs(self.angle_increment - other.angle_increment) <= tol
        )


def scan_geometry(msg: Any) -> ScanGeometry:
    """Check a LaserScan's fields agree with each other; ScanError naming the fault."""
    ranges = np.asarray(msg.ranges, dtype=np.float64)
    if ranges.ndim != 1 or ranges.size == 0:
        raise ScanError("scan has no ranges")
    values = {
        name: float(getattr(msg, name))
        for name in ("angle_min", "angle_max", "angle_increment", "range_min", "range_max")
    }
    for name, value in values.items():
        if not math.isfinite(value):
            raise ScanError(f"scan field {name} is not finite ({value})")
    inc = values["angle_increment"]
    if inc == 0.0 and ranges.size > 1:
        raise ScanError("scan angle_increment is 0 for more than one beam")
    expected_max = values["angle_min"] + (ranges.size - 1) * inc
    if abs(expected_max - values["angle_max"]) > max(abs(inc), 1e-6) * 1.01:
        raise ScanError(
            f"scan angles disagree: angle_min {values['angle_min']:.4f} + "
            f"{ranges.size - 1} x angle_increment {inc:.6f} = {expected_max:.4f}, "
            f"but angle_max is {values['angle_max']:.4f}"
        )
    if not 0.0 <= values["range_min"] < values["range_max"]:
        raise ScanError(
            f"scan range limits are inconsistent: range_min {values['range_min']} "
            f"range_max {values['range_max']}"
        )
    return ScanGeometry(
        values["angle_min"], inc, int(ranges.size), values["range_min"], values["range_max"]
    )


def clean_ranges(raw: NDArray, range_min: float, range_max: float) -> NDArray[np.float64]:
    """REP 117 ranges from a driver's: invalid -> NaN, beyond range -> +inf.

    urg_node's quirks: a raw 0 ("no data") is published as NaN or 0, and the
    URG's error codes appear as values below ``range_min``; all are invalid,
    not "too close", so they become NaN. Explicit ``-inf`` (too close) is kept.
    """
    r = np.array(raw, dtype=np.float64)
    finite = np.isfinite(r)
    r[finite & (r < range_min)] = np.nan
    r[finite & (r > range_max)] = np.inf
    return r


def resample(
    ranges: NDArray[np.float64], geometry: ScanGeometry, target: LidarConfig | None = None
) -> NDArray[np.float64]:
    """Ranges on the target lidar's beams: the nearest source beam, NaN outside its view."""
    target = target or LidarConfig()
    angles = target.angles()
    if geometry.count == 1:
        index = np.zeros(angles.shape, dtype=np.intp)
        inside = np.abs(angles - geometry.angle_min) <= 1e-9
    else:
        position = (angles - geometry.angle_min) / geometry.angle_increment
        index = np.rint(position).astype(np.intp)
        inside = (position >= -0.5) & (position <= geometry.count - 0.5)
    out = np.full(angles.shape, np.nan)
    out[inside] = ranges[np.clip(index[inside], 0, geometry.count - 1)]
    out[np.isfinite(out) & (out > target.max_range_m)] = np.inf
    out[np.isfinite(out) & (out < target.min_range_m)] = -np.inf
    return out


def laserscan_to_ranges(msg: Any, target: LidarConfig | None = None) -> NDArray[np.float64]:
    """A LaserScan message as the model's ranges (667,), REP 117 encoded.

    Raises:
        ScanError: inconsistent fields, or not one valid beam (all NaN reads as free
            space to a controller, so such a scan is refused, not driven on).
    """
    geometry = scan_geometry(msg)
    cleaned = clean_ranges(np.asarray(msg.ranges), geometry.range_min, geometry.range_max)
    if np.isnan(cleaned).all():
        raise ScanError(f"scan has no valid range: all {geometry.count} beams are NaN or invalid")
    return resample(cleaned, geometry, target)


@dataclass(frozen=True)
class ScanLayout:
    """The beams a scanner publishes, and the lidar model that casts them.

    Attributes:
        name: ``model`` or ``urg``.
        angle_min, angle_max: first and last beam angle, radians CCW from forward.
        beams: number of beams.
    """

    name: str
    angle_min: float
    angle_max: float
    beams: int

    @property
    def angle_increment(self) -> float:
        return (self.angle_max - self.angle_min) / (self.beams - 1)

    @property
    def centre(self) -> float:
        """Angle of the middle of the field of view (a URG's is 3 mrad left of forward)."""
        return (self.angle_max + self.angle_min) / 2.0

    def lidar(self, base: LidarConfig | None = None) -> LidarConfig:
        """The lidar model with these beams (symmetric about :attr:`centre`)."""
        fov = math.degrees(self.angle_max - self.angle_min)
        return replace(base or LidarConfig(), beams=self.beams, fov_deg=fov)


_MODEL = LidarConfig()
#: The simulator's own beams: 667 over 240 degrees.
MODEL_LAYOUT = ScanLayout(
    "model",
    _MODEL.angle_min,
    _MODEL.angle_min + (_MODEL.beams - 1) * _MODEL.angle_increment,
    _MODEL.beams,
)
#: The Hokuyo URG-04LX as urg_node publishes it: 683 beams, -2.086 to +2.092 rad.
URG_LAYOUT = ScanLayout("urg", -2.086213718, 2.092349435, 683)
LAYOUTS = {layout.name: layout for layout in (MODEL_LAYOUT, URG_LAYOUT)}
