"""A robot that behaves like a real one: lidar, compass and motion errors, as configs.

Everything here is off by default (``Realism()`` is the perfect robot, and the
simulator then draws exactly the random numbers it always drew), and every error
is drawn from the simulator's own seeded generator, so the same seed gives the
same noisy scans, headings and slips.

Defaults and the named profiles (``none``, ``urg04lx``, ``harsh``):

* **lidar** (Hokuyo URG-04LX datasheet): accuracy +-10 mm from 60 mm to 1 m and
  1 % of the range beyond, taken here as 1 sigma; the real beam pattern, 683
  steps of 360/1024 deg (239.77 deg), cast as such and resampled onto the 667
  simulated beams by nearest angle (what the ROS adapter does with a real scan);
  dropouts (``NaN``: dark or glancing surfaces) and spurious short returns (dust,
  mixed pixels at edges), whose rates are not in the datasheet and are guesses;
* **compass**: Gaussian noise, a constant bias (an uncalibrated magnetometer)
  and a position-dependent disturbance near obstacles (steel in walls and
  furniture): a smooth heading error ``amplitude * exp(-clearance / decay) *
  sin(x k) cos(y k)`` that is the same every time the robot passes a point;
* **motion**: per-move wheel slip as Gaussian errors on a move's arc length
  (a fraction of it) and heading change; the swept collision check drives the
  slipped arc, so contact stays exact;
* **scan skew** (:mod:`selfnav.sim.skew`): a URG-04LX scan takes 100 ms
  (datasheet: 100 ms/scan), and the robot keeps moving meanwhile, so each beam
  leaves from a different pose along the last move; de-skewing from odometry is an
  option of the controller input;
* **actuation latency**: a new command reaches the wheels ``latency_ms`` late, and
  until then the previous command goes on (a stopped robot stays stopped); the
  swept check drives both pieces.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np
from numba import njit
from numpy.typing import NDArray

from selfnav.sim.lidar import LidarConfig

PROFILES = ("none", "urg04lx", "harsh")
#: URG-04LX: 1024 steps per revolution, 683 of them (steps 44..726) in the 240 deg view.
URG_STEPS = 683
URG_INCREMENT_RAD = 2.0 * math.pi / 1024


def _check(config: object, rules: dict[str, tuple[float, float]]) -> None:
    """Each named field is a finite number in [lo, hi]; the error names the field."""
    name = type(config).__name__
    for attr, (lo, hi) in rules.items():
        value = getattr(config, attr)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"{name}.{attr}: expected a number, got {value!r}")
        if not (math.isfinite(value) and lo <= value <= hi):
            raise ValueError(f"{name}.{attr}: must be in [{lo:g}, {hi:g}], got {value!r}")


@dataclass(frozen=True)
class LidarRealism:
    """Range errors of a real scanner.

    Attributes:
        noise: the datasheet's accuracy model (10 mm to 1 m, 1 % beyond, 1 sigma).
        near_sigma_m: 1-sigma error up to ``near_limit_m``, metres.
        near_limit_m: range below which the error is absolute, metres.
        far_sigma_fraction: 1-sigma error beyond it, as a fraction of the range.
        dropout_prob: chance that a beam returns ``NaN``.
        spurious_prob: chance that a beam returns a short range, uniform between the
            minimum range and its true range (or ``max_range_m`` if it saw nothing).
        urg_beams: cast the URG-04LX's own 683 beams and resample them onto the
            configured beams by nearest angle.
        scan_time_ms: how long one scan takes, beam 0 first (0: instantaneous, no skew).
    """

    # The datasheet's model is the plain lidar's: its numbers are kept there.
    noise: bool = False
    near_sigma_m: float = LidarConfig.near_sigma_m
    near_limit_m: float = LidarConfig.near_limit_m
    far_sigma_fraction: float = LidarConfig.far_sigma_fraction
    dropout_prob: float = 0.0
    spurious_prob: float = 0.0
    urg_beams: bool = False
    scan_time_ms: float = 0.0

    def __post_init__(self) -> None:
        _check(
            self,
            {
                "scan_time_ms": (0, 1000),
                "near_sigma_m": (0, 1),
                "near_limit_m": (0, 100),
                "far_sigma_fraction": (0, 1),
                "dropout_prob": (0, 1),
                "spurious_prob": (0, 1),
            },
        )

    @property
    def active(self) -> bool:
        return (
            self.noise
            or self.dropout_prob > 0
            or self.spurious_prob > 0
            or self.urg_beams
            or self.scan_time_ms > 0
        )


@dataclass(frozen=True)
class CompassRealism:
    """Heading errors of a magnetometer.

    Attributes:
        noise_std_deg: 1-sigma noise on each reading, degrees.
        bias_deg: a constant offset, degrees (clockwise positive, as bearings).
        disturbance_deg: peak heading error right at an obstacle, degrees.
        disturbance_decay_m: distance over which the disturbance fades (1/e), metres.
        disturbance_wavelength_m: spatial period of the disturbance pattern, metres.
    """

    noise_std_deg: float = 0.0
    bias_deg: float = 0.0
    disturbance_deg: float = 0.0
    disturbance_decay_m: float = 0.5
    disturbance_wavelength_m: float = 3.0

    def __post_init__(self) -> None:
        _check(
            self,
            {
                "noise_std_deg": (0, 180),
                "bias_deg": (-180, 180),
                "disturbance_deg": (0, 180),
                "disturbance_decay_m": (1e-6, 1e3),
                "disturbance_wavelength_m": (1e-6, 1e3),
            },
        )

    @property
    def active(self) -> bool:
        return self.noise_std_deg > 0 or self.bias_deg != 0 or self.disturbance_deg > 0


@dataclass(frozen=True)
class MotionRealism:
    """Wheel slip and actuation latency.

    Attributes:
        arc_sigma_fraction: 1-sigma error of a move's arc length, as a fraction of it.
        heading_sigma_deg: 1-sigma error of a move's heading change, degrees.
        latency_ms: how late a command reaches the wheels; the previous command
            drives on for that long (at most 1000 ms, under one 3.2 s move).
    """

    arc_sigma_fraction: float = 0.0
    heading_sigma_deg: float = 0.0
    latency_ms: float = 0.0

    def __post_init__(self) -> None:
        _check(
            self,
            {"arc_sigma_fraction": (0, 0.5), "heading_sigma_deg": (0, 90), "latency_ms": (0, 1000)},
        )

    @property
    def active(self) -> bool:
        return self.arc_sigma_fraction > 0 or self.heading_sigma_deg > 0 or self.latency_ms > 0

    def kernel_array(self, period_s: float) -> NDArray[np.float64]:
        """``[arc_sigma, heading_sigma_rad, latency_fraction]`` for the compiled walkers,
        the latency as a fraction of a move lasting ``period_s``."""
        return np.array(
            [
                self.arc_sigma_fraction,
                math.radians(self.heading_sigma_deg),
                self.latency_ms / 1000.0 / period_s,
            ]
        )


@dataclass(frozen=True)
class Realism:
    """Lidar, compass and motion realism together; ``Realism()`` is the perfect robot.

    Attributes:
        name: the profile it came from (``custom`` when built by hand).
        lidar: range errors and the real beam pattern.
        compass: heading noise, bias and disturbance near obstacles.
        motion: wheel slip.
    """

    name: str = "none"
    lidar: LidarRealism = field(default_factory=LidarRealism)
    compass: CompassRealism = field(default_factory=CompassRealism)
    motion: MotionRealism = field(default_factory=MotionRealism)

    @property
    def active(self) -> bool:
        return self.lidar.active or self.compass.active or self.motion.active

    @classmethod
    def profile(cls, name: str) -> Realism:
        """A named profile: ``none``, ``urg04lx`` (a good robot) or ``harsh`` (a bad day)."""
        if name == "none":
            return cls()
        if name == "urg04lx":
            return cls(
                "urg04lx",
                LidarRealism(
                    noise=True,
                    dropout_prob=0.005,
                    spurious_prob=0.001,
                    urg_beams=True,
                    scan_time_ms=100.0,
                ),
                CompassRealism(noise_std_deg=1.5, bias_deg=2.0, disturbance_deg=5.0),
                MotionRealism(arc_sigma_fraction=0.02, heading_sigma_deg=1.0, latency_ms=50.0),
            )
        if name == "harsh":
            return cls(
                "harsh",
                LidarRealism(
                    noise=True,
                    near_sigma_m=0.02,
                    far_sigma_fraction=0.02,
                    dropout_prob=0.03,
                    spurious_prob=0.01,
                    urg_beams=True,
                    scan_time_ms=100.0,
                ),
                CompassRealism(
                    noise_std_deg=4.0, bias_deg=8.0, disturbance_deg=15.0, disturbance_decay_m=1.0
                ),
                MotionRealism(arc_sigma_fraction=0.05, heading_sigma_deg=3.0, latency_ms=200.0),
            )
        raise ValueError(f"unknown realism profile {name!r}: expected one of {', '.join(PROFILES)}")

    @classmethod
    def parse(cls, value: Realism | str | None) -> Realism:
        """A :class:`Realism`, a profile name, or None (the perfect robot)."""
        if value is None:
            return cls()
        if isinstance(value, Realism):
            return value
        return cls.profile(value)

    def as_dict(self) -> dict:
        """Every setting, for a run's metadata."""
        out: dict = {"name": self.name}
        for part in ("lidar", "compass", "motion"):
            cfg = getattr(self, part)
            out[part] = {f.name: getattr(cfg, f.name) for f in fields(cfg)}
        return out


# -- applying it --------------------------------------------------------------------------


def urg_config(target: LidarConfig) -> LidarConfig:
    """The URG-04LX's own beam pattern, with ``target``'s range limits."""
    fov = math.degrees(URG_INCREMENT_RAD * (URG_STEPS - 1))
    return LidarConfig(
        beams=URG_STEPS, fov_deg=fov, max_range_m=target.max_range_m, min_range_m=target.min_range_m
    )


def nearest_beams(source: LidarConfig, target: LidarConfig) -> NDArray[np.intp]:
    """For each target beam, the source beam nearest in angle."""
    index = np.rint((target.angles() - source.angle_min) / source.angle_increment)
    return np.clip(index, 0, source.beams - 1).astype(np.intp)


def bernoulli_positions(n: int, p: float, rng: np.random.Generator) -> NDArray[np.intp]:
    """Indices in ``0..n-1`` each chosen independently with chance ``p``.

    Drawn as a Bernoulli process by its geometric gaps, so a rare event over
    millions of beams costs draws for the events, not for every beam.
    """
    if p <= 0 or n == 0:
        return np.empty(0, dtype=np.intp)
    if p >= 0.2:
        return np.flatnonzero(rng.random(n) < p)
    expected = n * p
    parts, end = [], -1
    while end < n - 1:
        gaps = rng.geometric(p, size=int(expected + 6 * math.sqrt(expected) + 16))
        positions = end + np.cumsum(gaps)
        parts.append(positions)
        end = int(positions[-1])
    every = np.concatenate(parts)
    return every[every < n].astype(np.intp)


@njit(cache=True)
def _pick(source, index, out):  # pragma: no cover - compiled
    """``out[i, j] = source[i, index[j]]``; returns how many of them are finite."""
    finite = 0
    for i in range(out.shape[0]):
        for j in range(out.shape[1]):
            r = source[i, index[j]]
            out[i, j] = r
            if math.isfinite(r):
                finite += 1
    return finite


@njit(cache=True)
def _add_noise(
    ranges, normals, near_sigma, near_limit, far_fraction, max_range, min_range
):  # pragma: no cover - compiled
    """Move the k-th finite range by ``normals[k]`` sigmas of the datasheet's error, in
    place, REP 117 re-encoded."""
    flat = ranges.reshape(-1)
    k = 0
    for i in range(flat.shape[0]):
        r = flat[i]
        if not math.isfinite(r):
            continue
        sigma = near_sigma if r <= near_limit else far_fraction * r
        r += normals[k] * sigma
        k += 1
        if r > max_range:
            r = math.inf
        elif r < min_range:
            r = -math.inf
        flat[i] = r


def range_errors(
    ranges: NDArray[np.float64],
    config: LidarRealism,
    lidar: LidarConfig,
    rng: np.random.Generator,
    index: NDArray[np.intp] | None = None,
) -> NDArray[np.float64]:
    """Noise, spurious short returns and dropouts, REP 117 kept, as a new array.

    ``index`` picks each output beam's source column first (the URG-04LX's beams
    resampled onto the configured ones); None keeps the columns as they are.
    """
    ranges = np.ascontiguousarray(ranges, dtype=np.float64)
    columns = np.arange(ranges.shape[-1]) if index is None else index
    source = ranges.reshape(-1, ranges.shape[-1])
    out = np.empty((source.shape[0], len(columns)))
    finite = _pick(source, np.ascontiguousarray(columns, dtype=np.intp), out)
    if config.noise:
        normals = rng.standard_normal(finite, dtype=np.float32)
        _add_noise(
            out,
            normals,
            config.near_sigma_m,
            config.near_limit_m,
            config.far_sigma_fraction,
            lidar.max_range_m,
            lidar.min_range_m,
        )
    ranges = out.reshape((*ranges.shape[:-1], len(columns)))
    flat = ranges.reshape(-1)
    if config.spurious_prob > 0:
        hit = bernoulli_positions(flat.size, config.spurious_prob, rng)
        top = np.where(np.isfinite(flat[hit]), flat[hit], lidar.max_range_m)
        fraction = rng.random(hit.size)
        flat[hit] = lidar.min_range_m + fraction * np.maximum(top - lidar.min_range_m, 0.0)
    if config.dropout_prob > 0:
        flat[bernoulli_positions(flat.size, config.dropout_prob, rng)] = np.nan
    return ranges


def disturbance_deg(config: CompassRealism, x, y, clearance_m):
    """The position-dependent heading error near obstacles, degrees (scalars or arrays)."""
    if config.disturbance_deg <= 0:
        return 0.0
    k = 2.0 * math.pi / config.disturbance_wavelength_m
    fade = np.exp(-np.maximum(clearance_m, 0.0) / config.disturbance_decay_m)
    return config.disturbance_deg * fade * np.sin(k * x + 0.7) * np.cos(k * y + 0.3)


def compass_errors_deg(
    config: CompassRealism,
    points: NDArray[np.float64],
    clearance_m: NDArray[np.float64],
    rng: np.random.Generator,
) -> NDArray[np.float64]:
    """Heading errors (n,) of readings at points (n, 2): bias, noise and disturbance."""
    error = np.full(len(points), float(config.bias_deg))
    if config.noise_std_deg > 0:
        error += rng.normal(0.0, config.noise_std_deg, size=len(points))
    if config.disturbance_deg > 0:
        error += disturbance_deg(config, points[:, 0], points[:, 1], clearance_m)
    return error


def slipped(
    move: NDArray[np.float64], config: MotionRealism, rng: np.random.Generator
) -> NDArray[np.float64]:
    """A move ``[linear_m, angular_rad]`` as the wheels really drive it."""
    if not config.active:
        return move
    linear = move[0] * max(0.0, 1.0 + rng.normal(0.0, config.arc_sigma_fraction))
    angular = move[1] + math.radians(rng.normal(0.0, config.heading_sigma_deg))
    return np.array([linear, angular])
