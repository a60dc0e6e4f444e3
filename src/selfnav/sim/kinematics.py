"""Differential-drive motion primitives and their exact arcs.

Each decision drives the wheels at fixed speeds for a fixed number of control
loops, so its motion is a circular arc (or a straight segment) fully described by
its length and its heading change. The paper reports the results of those
primitives (straight 0.45 m; a turn is an arc of 0.34 m turning 20.4 deg), and
those figures are the defaults. They are 0.7 % apart from what any single wheel
radius gives for its 1.0 / 0.5 rad/s wheel speeds, so wheel-level configuration
goes through :meth:`RobotConfig.from_wheels`, which derives the arcs instead.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numba import njit
from numpy.typing import NDArray

from selfnav.decision import Decision
from selfnav.frames import Pose


@dataclass(frozen=True)
class Move:
    """One motion primitive: arc length driven and heading change over one decision."""

    linear_m: float
    angular_rad: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.linear_m) and self.linear_m >= 0):
            raise ValueError(f"Move.linear_m must be finite and >= 0, got {self.linear_m!r}")
        if not math.isfinite(self.angular_rad):
            raise ValueError(f"Move.angular_rad must be finite, got {self.angular_rad!r}")


def _paper_moves() -> dict[Decision, Move]:
    turn = math.radians(20.4)
    return {
        Decision.STRAIGHT: Move(0.45, 0.0),
        Decision.LEFT: Move(0.34, turn),
        Decision.RIGHT: Move(0.34, -turn),
    }


@dataclass(frozen=True)
class RobotConfig:
    """The robot's body and motion primitives.

    Attributes:
        moves: the arc of each decision; the paper's results by default.
        loops: control loops per decision (the paper's 100).
        loop_period_s: one control loop, seconds (32 ms: Webots' default step).
        bumper: ``"circle"`` (exact swept test) or ``"rectangle"`` (conservative:
            may stop up to 6 mm early, never misses; see :mod:`selfnav.sim.collision`).
        bumper_radius_m: radius of the circular bumper, centred on the robot.
        bumper_length_m: rectangle bumper size along the robot's forward axis.
        bumper_width_m: rectangle bumper size across the robot.
    """

    moves: dict[Decision, Move] = field(default_factory=_paper_moves)
    loops: int = 100
    loop_period_s: float = 0.032
    bumper: Literal["circle", "rectangle"] = "circle"
    bumper_radius_m: float = 0.30
    bumper_length_m: float = 0.60
    bumper_width_m: float = 0.60

    def __post_init__(self) -> None:
        missing = [d.name for d in Decision if d not in self.moves]
        if missing:
            raise ValueError(f"RobotConfig.moves lacks decisions {missing}")
        if self.loops <= 0 or not self.loop_period_s > 0:
            raise ValueError("RobotConfig.loops and loop_period_s must be positive")
        if self.bumper not in ("circle", "rectangle"):
            raise ValueError(
                f"RobotConfig.bumper must be 'circle' or 'rectangle', got {self.bumper!r}"
            )
        for name in ("bumper_radius_m", "bumper_length_m", "bumper_width_m"):
            if not getattr(self, name) > 0:
                raise ValueError(f"RobotConfig.{name} must be > 0, got {getattr(self, name)!r}")

    @property
    def decision_period_s(self) -> float:
        """Duration of one decision's motion, seconds."""
        return self.loops * self.loop_period_s

    @property
    def bumper_extent_m(self) -> float:
        """Radius of a circle around the robot centre that holds the whole bumper."""
        if self.bumper == "circle":
            return self.bumper_radius_m
        return math.hypot(self.bumper_length_m, self.bumper_width_m) / 2.0

    def bumper_array(self) -> NDArray[np.float64]:
        """``[kind, radius, half_length, half_width]`` for the collision kernels."""
        kind = 0.0 if self.bumper == "circle" else 1.0
        return np.array(
            [kind, self.bumper_radius_m, self.bumper_length_m / 2, self.bumper_width_m / 2]
        )

    def turns_deg(self) -> dict[Decision, float]:
        """Heading change of each decision's move, degrees CCW (LEFT +20.4 by default)."""
        return {d: math.degrees(m.angular_rad) for d, m in self.moves.items()}

    def move_table(self) -> NDArray[np.float64]:
        """Moves as a (4, 2) array indexed by decision number (row 0 unused), for kernels."""
        table = np.zeros((4, 2), dtype=np.float64)
        for decision, move in self.moves.items():
            table[int(decision)] = (move.linear_m, move.angular_rad)
        return table

    def velocity(self, decision: Decision) -> tuple[float, float]:
        """Linear (m/s) and angular (rad/s) velocity that drive ``decision``'s arc."""
        move = self.moves[Decision.parse(decision)]
        return move.linear_m / self.decision_period_s, move.angular_rad / self.decision_period_s

    @classmethod
    def from_wheels(
        cls,
        wheel_radius_m: float = 0.1406,
        axle_track_m: float = 0.632,
        wheel_speeds_rad_s: dict[Decision, tuple[float, float]] | None = None,
        loops: int = 100,
        loop_period_s: float = 0.032,
        **body: object,
    ) -> RobotConfig:
        """Derive the arcs from wheel speeds ``(left, right)`` as a real robot defines them."""
        speeds = wheel_speeds_rad_s or {
            Decision.STRAIGHT: (1.0, 1.0),
            Decision.LEFT: (0.5, 1.0),
            Decision.RIGHT: (1.0, 0.5),
        }
        period = loops * loop_period_s
        moves: dict[Decision, Move] = {}
        for d, (left, right) in speeds.items():
            decision = Decision.parse(d)
            linear = wheel_radius_m * (left + right) / 2.0 * period
            if linear < 0:
                raise ValueError(
                    f"RobotConfig.from_wheels: wheel speeds ({left}, {right}) for "
                    f"{decision.name} drive backwards; moves must go forwards"
                )
            moves[decision] = Move(linear, wheel_radius_m * (right - left) / axle_track_m * period)
        return cls(moves=moves, loops=loops, loop_period_s=loop_period_s, **body)  # type: ignore[arg-type]


@njit(cache=True)
def advance_xyyaw(x, y, yaw, linear_m, angular_rad, fraction):  # pragma: no cover - compiled
    """Pose after ``fraction`` of an arc: exact, via the chord, stable as the turn -> 0."""
    length = linear_m * fraction
    turn = angular_rad * fraction
    half = 0.5 * turn
    chord = length * (math.sin(half) / half if abs(half) > 1e-12 else 1.0)
    nx = x + chord * math.cos(yaw + half)
    ny = y + chord * math.sin(yaw + half)
    nyaw = math.pi - (math.pi - (yaw + turn)) % (2.0 * math.pi)
    return nx, ny, nyaw


def advance(pose: Pose, move: Move, fraction: float = 1.0) -> Pose:
    """The pose reached after driving ``fraction`` (0..1) of ``move`` from ``pose``."""
    x, y, yaw = advance_xyyaw(pose.x, pose.y, pose.yaw, move.linear_m, move.angular_rad, fraction)
    return Pose(x, y, yaw)
