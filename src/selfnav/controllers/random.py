"""The random controller: the paper's unsupervised explorer, and a lower reference."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from selfnav.decision import Decision
from selfnav.readings import read_scan
from selfnav.sim.lidar import LidarConfig


class RandomController:
    """Picks one of the three moves uniformly at random from its own seeded generator.

    It ignores what it reads, but refuses bad sensor data by the same rule as every
    controller (:func:`selfnav.readings.read_scan`): a robot whose lidar is dead must
    stop, whichever controller drives it.
    """

    def __init__(self, seed: int | None = None, lidar: LidarConfig | None = None) -> None:
        self.rng = np.random.default_rng(seed)
        self.lidar = lidar or LidarConfig()

    def decide(
        self, ranges: NDArray[np.float64], bearing_deg: float, goal_bearing_deg: float = 0.0
    ) -> Decision:
        read_scan(ranges, self.lidar.beams, bearing_deg, goal_bearing_deg)
        return Decision(int(self.rng.integers(1, 4)))
