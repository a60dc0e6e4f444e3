"""Driving by hand under the paper's supervised protocol, recorded as ``human`` records.

The protocol (SPEC section 5): the driver heads for the goal when possible; the
robot is reset on a collision, on reaching the goal end, and after five
consecutive decisions taken in sector N, so that every orientation is covered.
Every decision is a record, ``good`` when its move did not collide, ``bad`` when
it did; records are flushed to a new shard every ``chunk`` decisions, so a
crash loses at most one chunk. This module is free of any window toolkit.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from selfnav.decision import Decision
from selfnav.frames import Sector, sector_of
from selfnav.sim.simulator import Simulator, StepResult


class ManualSession:
    """A person's decisions, executed and recorded.

    Args:
        sim: the simulator driven (its seed fixes the resets).
        out: records directory, or None to record nothing.
        seed: written in every record's ``seed`` column.
        north_reset: reset after this many consecutive decisions in sector N (0: never).
        chunk: decisions per shard.
        source: the records' ``source`` column.
    """

    def __init__(
        self,
        sim: Simulator,
        out: str | Path | None,
        seed: int = 0,
        north_reset: int = 5,
        chunk: int = 200,
        source: str = "human",
    ) -> None:
        if north_reset < 0 or chunk <= 0:
            raise ValueError("north_reset must be >= 0 and chunk > 0")
        self.sim, self.out, self.seed = sim, Path(out) if out else None, seed
        self.north_reset, self.chunk, self.source = north_reset, chunk, source
        self.episode, self.step_in_episode, self.north_streak = 0, 0, 0
        self.decisions = self.collisions = self.resets = 0
        self.shards: list[Path] = []
        # Continue numbering after shards already there: nothing saved is overwritten.
        self._first_shard = len(list(self.out.glob(f"human-{seed}-*.parquet"))) if self.out else 0
        self._rows: list[tuple] = []
        self._ranges = sim.scan()
        self._bearing = sim.bearing_deg

    @property
    def ranges(self) -> np.ndarray:
        """The scan the next decision will be taken on."""
        return self._ranges

    @property
    def bearing_deg(self) -> float:
        """The compass bearing the next decision will be taken on."""
        return self._bearing

    def apply(self, decision: Decision | int | str) -> StepResult:
        """Execute one decision, record it, and apply the protocol's resets."""
        decision = Decision.parse(decision)
        start = self.sim.pose
        sector = sector_of(self._bearing, self.sim.goal_bearing_deg)
        result = self.sim.step(decision)
        self._rows.append(
            (
                self._ranges,
                start.x,
                start.y,
                start.yaw,
                self._bearing,
                int(decision),
                not result.collided,
                self.episode,
                self.step_in_episode,
            )
        )
        self.decisions += 1
        self.collisions += int(result.collided)
        self.step_in_episode += 1
        self.north_streak = self.north_streak + 1 if sector is Sector.N else 0
        if (
            result.collided
            or result.reached_goal
            or (self.north_reset and self.north_streak >= self.north_reset)
        ):
            self.sim.reset()
            self.resets += 1
            self.episode += 1
            self.step_in_episode = self.north_streak = 0
        if len(self._rows) >= self.chunk:
            self.flush()
        self._ranges = self.sim.scan()
        self._bearing = self.sim.bearing_deg
        return result

    def flush(self) -> Path | None:
        """Write the decisions not yet saved as one shard; returns its path."""
        if not self._rows or self.out is None:
            self._rows.clear()
            return None
        from selfnav.data.dataset import append_shard
        from selfnav.data.records import decision_table

        ranges, x, y, yaw, bearing, decision, good, episode, step = zip(*self._rows, strict=True)
        table = decision_table(
            np.array(ranges, dtype=np.float32),
            np.column_stack([x, y, yaw]),
            bearing,
            decision,
            good,
            goal_bearing_deg=self.sim.goal_bearing_deg,
            source=self.source,
            world_id=self.sim.world.world_id,
            seed=self.seed,
            episodes=episode,
            steps=step,
        )
        shard = append_shard(
            self.out, table, f"human-{self.seed}-{self._first_shard + len(self.shards):05d}"
        )
        self.shards.append(shard)
        self._rows.clear()
        return shard
