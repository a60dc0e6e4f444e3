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
  slipped arc, so contact stays exact.

Not modelled yet (see the CHANGELOG): scan skew while moving and its de-skewing,
and actuation latency.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np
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
    """

    noise: bool = False
    near_sigma_m: float = 0.01
    near_limit_m: float = 1.0
    far_sigma_fraction: float = 0.01
    dropout_prob: float = 0.0
    spurious_prob: float = 0.0
    urg_beams: bool = False

    def __post_init__(self) -> None:
        _check(
            self,
            {
                "near_sigma_m": (0, 1),
                "near_limit_m": (0, 100),
                "far_sigma_fraction": (0, 1),
                "dropout_prob": (0, 1),
                "spurious_prob": (0, 1),
            },
        )

    @property
    def active(self) -> bool:
        return self.noise or self.dropout_prob > 0 or self.spurious_prob > 0 or self.urg_beams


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
    """Wheel slip: each move's arc length and heading change come out a little wrong.

    Attributes:
        arc_sigma_fraction: 1-sigma error of a move's arc length, as a fraction of it.
        heading_sigma_deg: 1-sigma error of a move's heading change, degrees.
    """

    arc_sigma_fraction: float = 0.0
    heading_sigma_deg: float = 0.0

    def __post_init__(self) -> None:
        _check(self, {"arc_sigma_fraction": (0, 0.5), "heading_sigma_deg": (0, 90)})

    @property
    def active(self) -> bool:
        return self.arc_sigma_fraction > 0 or self.heading_sigma_deg > 0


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
                LidarRealism(noise=True, dropout_prob=0.005, spurious_prob=0.001, urg_beams=True),
                CompassRealism(noise_std_deg=1.5, bias_deg=2.0, disturbance_deg=5.0),
                MotionRealism(arc_sigma_fraction=0.02, heading_sigma_deg=1.0),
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
                ),
                CompassRealism(
                    noise_std_deg=4.0, bias_deg=8.0, disturbance_deg=15.0, disturbance_decay_m=1.0
                ),
                MotionRealism(arc_sigma_fraction=0.05, heading_sigma_deg=3.0),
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


def range_errors(
    ranges: NDArray[np.float64], config: LidarRealism, lidar: LidarConfig, rng: np.random.Generator
) -> NDArray[np.float64]:
    """Noise, spurious short returns and dropouts, in place, REP 117 kept."""
    if config.noise:
        finite = np.isfinite(ranges)
        r = ranges[finite]
        sigma = np.where(
            r <= config.near_limit_m, config.near_sigma_m, config.far_sigma_fraction * r
        )
        r = r + rng.normal(0.0, 1.0, size=r.shape) * sigma
        r = np.where(r > lidar.max_range_m, np.inf, np.where(r < lidar.min_range_m, -np.inf, r))
        ranges[finite] = r
    if config.spurious_prob > 0:
        hit = rng.random(ranges.shape) < config.spurious_prob
        top = np.where(np.isfinite(ranges), ranges, lidar.max_range_m)
        fraction = rng.random(ranges.shape)
        short = lidar.min_range_m + fraction * np.maximum(top - lidar.min_range_m, 0.0)
        ranges[hit] = short[hit]
    if config.dropout_prob > 0:
        ranges[rng.random(ranges.shape) < config.dropout_prob] = np.nan
    return ranges


def disturbance_deg(config: CompassRealism, x: float, y: float, clearance_m: float) -> float:
    """The position-dependent heading error near obstacles, degrees."""
    if config.disturbance_deg <= 0:
        return 0.0
    k = 2.0 * math.pi / config.disturbance_wavelength_m
    fade = math.exp(-max(clearance_m, 0.0) / config.disturbance_decay_m)
    return config.disturbance_deg * fade * math.sin(k * x + 0.7) * math.cos(k * y + 0.3)


def slipped(
    move: NDArray[np.float64], config: MotionRealism, rng: np.random.Generator
) -> NDArray[np.float64]:
    """A move ``[linear_m, angular_rad]`` as the wheels really drive it."""
    if not config.active:
        return move
    linear = move[0] * max(0.0, 1.0 + rng.normal(0.0, config.arc_sigma_fraction))
    angular = move[1] + math.radians(rng.normal(0.0, config.heading_sigma_deg))
    return np.array([linear, angular])
