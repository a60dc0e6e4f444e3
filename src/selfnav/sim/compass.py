"""The magnetometer: the robot's compass bearing, with optional Gaussian noise."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from selfnav.frames import yaw_to_bearing_deg


@dataclass(frozen=True)
class CompassConfig:
    """Attributes:
    noise_std_deg: 1-sigma bearing error, degrees (0: exact).
    """

    noise_std_deg: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.noise_std_deg) and self.noise_std_deg >= 0):
            raise ValueError(f"CompassConfig.noise_std_deg must be >= 0, got {self.noise_std_deg}")


def read_bearing_deg(yaw_rad: float, config: CompassConfig, rng: np.random.Generator) -> float:
    """Compass bearing in [0, 360) for a true yaw, noise drawn from ``rng`` when configured."""
    bearing = float(yaw_to_bearing_deg(yaw_rad))
    if config.noise_std_deg > 0:
        bearing = (bearing + rng.normal(0.0, config.noise_std_deg)) % 360.0
    return bearing
