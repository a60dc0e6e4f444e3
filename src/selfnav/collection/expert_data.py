"""The supervised protocol, with the expert standing in for the paper's operator.

The operator headed for the goal whenever possible and the robot was reset on a
collision, on reaching the goal end, and after five consecutive decisions of
travel in sector N "so that every orientation is covered" (SPEC section 5).
Every decision is a record: ``good`` when its move did not collide, ``bad``
when it did (the expert rarely collides; when it does, the place was a trap
its look-ahead could not avoid).

Motion realism (slip, latency) drives each chosen move through
:func:`selfnav.sim.actuation.actuated_move`, drawing from a second generator; the
expert still plans with the ideal moves, as a real one would.
"""

from __future__ import annotations

import numpy as np

from selfnav.collection.unsupervised import RawRecords
from selfnav.controllers.expert import Expert, ExpertConfig
from selfnav.frames import Sector, sector_of, yaw_to_bearing_deg
from selfnav.sim.actuation import actuated_move
from selfnav.sim.compiled import Arena, at_goal, move, random_reset
from selfnav.sim.kinematics import RobotConfig
from selfnav.sim.realism import MotionRealism
from selfnav.sim.shapes import WorldError
from selfnav.sim.world import World

#: Counter names of the expert walk.
COUNTERS = ("decisions", "collisions", "goal_arrivals", "north_resets", "episodes", "bad")


class ExpertWalker:
    """The expert driving under the supervised protocol, from its own seeded generator.

    Args:
        world: the world driven in.
        rng: every random draw (the resets) comes from it.
        robot: the robot (the paper's by default).
        goal_bearing_deg: the goal, degrees clockwise from north.
        config: the expert's search (``depth`` and scoring).
        north_reset: reset after this many consecutive decisions taken in sector N
            (0: never).
        motion: wheel slip and actuation latency (none by default).
        noise_rng: the generator slip is drawn from (needed when ``motion`` is on).
    """

    def __init__(
        self,
        world: World,
        rng: np.random.Generator,
        robot: RobotConfig | None = None,
        goal_bearing_deg: float = 0.0,
        config: ExpertConfig | None = None,
        north_reset: int = 5,
        motion: MotionRealism | None = None,
        noise_rng: np.random.Generator | None = None,
    ) -> None:
        if north_reset < 0:
            raise ValueError(f"north_reset must be >= 0, got {north_reset}")
        config = config or ExpertConfig()
        self.expert = Expert(world, robot, config.depth, goal_bearing_deg, config=config)
        self.arena: Arena = self.expert.arena
        self.rng = rng
        self.goal_bearing_deg = float(goal_bearing_deg)
        self.north_reset = int(north_reset)
        self._counts = dict.fromkeys(COUNTERS, 0)
        self._pose: tuple[float, float, float] | None = None
        self._episode = -1
        self._step = 0
        self._north = 0
        self._good = 0
        motion = motion or MotionRealism()
        if motion.active and noise_rng is None:
            raise ValueError("motion realism needs a noise_rng to draw slips from")
        self._motion = motion.kernel_array(self.arena.period_s) if motion.active else None
        self._noise_rng = noise_rng
        self._driving = np.zeros(2)

    @property
    def good(self) -> int:
        """Good records emitted so far."""
        return self._good

    @property
    def counts(self) -> dict[str, int]:
        """Decisions, collisions, goal arrivals, resets after N travel, episodes, bad records."""
        return dict(self._counts)

    def _reset(self) -> tuple[float, float, float]:
        a = self.arena
        ok, x, y, yaw = random_reset(
            self.rng, a.zones, a.bumper, a.bounds, a.polygons, a.centres, a.radii
        )
        if not ok:
            raise WorldError("no start zone has room for the robot's bumper")
        self._episode += 1
        self._counts["episodes"] += 1
        self._step = 0
        self._north = 0
        self._driving = np.zeros(2)
        return x, y, yaw

    def run(self, good: int, max_decisions: int | None = None) -> RawRecords:
        """Drive on until ``good`` more good records (or ``max_decisions`` in all)."""
        if good < 0:
            raise ValueError(f"good must be >= 0, got {good}")
        a = self.arena
        target = self._good + good
        rows: list[tuple] = []
        while self._good < target and (
            max_decisions is None or self._counts["decisions"] < max_decisions
        ):
            if self._pose is None:
                self._pose = self._reset()
            x, y, yaw = self._pose
            d = self.expert.choose_xyyaw(x, y, yaw)
            arrival = self._driving
            hit, nx, ny, nyaw = self._move(x, y, yaw, d)
            self._counts["decisions"] += 1
            rows.append((x, y, yaw, d, not hit, self._episode, self._step, *arrival))
            if hit:
                self._counts["collisions"] += 1
                self._counts["bad"] += 1
                self._pose = None
                continue
            self._good += 1
            self._step += 1
            in_north = sector_of(float(yaw_to_bearing_deg(yaw)), self.goal_bearing_deg) is Sector.N
            self._north = self._north + 1 if in_north else 0
            self._pose = (nx, ny, nyaw)
            if at_goal(nx, ny, a.goal):
                self._counts["goal_arrivals"] += 1
                self._pose = None
            elif self.north_reset and self._north >= self.north_reset:
                self._counts["north_resets"] += 1
                self._pose = None
        if not rows:
            return RawRecords.concat([])
        table = np.array(rows, dtype=np.float64)
        return RawRecords(
            np.ascontiguousarray(table[:, :3]),
            table[:, 3].astype(np.int8),
            table[:, 4].astype(bool),
            table[:, 5].astype(np.int64),
            table[:, 6].astype(np.int64),
            np.ascontiguousarray(table[:, 7:9]),
        )

    def _move(self, x: float, y: float, yaw: float, d: int) -> tuple[bool, float, float, float]:
        """Drive decision ``d`` (with the motion realism, if any)."""
        a = self.arena
        if self._motion is None:
            self._driving = a.moves[d].copy()
            return move(x, y, yaw, d, a.moves, a.bumper, a.polygons, a.centres, a.radii)
        hit, nx, ny, nyaw, linear, angular = actuated_move(
            x,
            y,
            yaw,
            self._driving,
            a.moves[d, 0],
            a.moves[d, 1],
            self._motion,
            self._noise_rng,
            a.bumper,
            a.polygons,
            a.centres,
            a.radii,
        )
        self._driving = np.array([linear, angular])
        return hit, nx, ny, nyaw
