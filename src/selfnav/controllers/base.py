"""The one interface every controller implements."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from selfnav.decision import Decision


@runtime_checkable
class Controller(Protocol):
    """Maps one observation to one of the three moves."""

    def decide(
        self, ranges: NDArray[np.float64], bearing_deg: float, goal_bearing_deg: float = 0.0
    ) -> Decision:
        """Choose a move from a scan (REP 117 ranges) and a compass bearing (degrees)."""
        ...
