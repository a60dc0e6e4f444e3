"""The random controller: the paper's unsupervised explorer, and a lower reference."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from selfnav.decision import Decision


class RandomController:
    """Picks one of the three moves uniformly at random from its own seeded generator."""

    def __init__(self, seed: int | None = None) -> None:
        self.rng = np.random.default_rng(seed)

    def decide(
        self, ranges: NDArray[np.float64], bearing_deg: float, goal_bearing_deg: float = 0.0
    ) -> Decision:
        return Decision(int(self.rng.integers(1, 4)))
