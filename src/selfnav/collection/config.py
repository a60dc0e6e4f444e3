"""What a collection job is: its mode, size, seed and the options that change its records.

:class:`CollectConfig` is the one source of every default and choice; the command
line reads them from here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from selfnav.collection.unsupervised import PaperRules
from selfnav.controllers.expert import ExpertConfig
from selfnav.executors import BACKENDS as BACKENDS  # the command lines read it from here
from selfnav.sim.realism import PROFILES

MODES = ("unsupervised", "expert")
#: Good records per chunk (and per shard) unless asked otherwise.
DEFAULT_CHUNK_GOOD = 10_000
#: Largest seed or count a record's int64 columns hold.
INT64_MAX = 2**63 - 1
#: ``episode = chunk * EPISODE_STRIDE + run within the chunk``.
EPISODE_STRIDE = 1_000_000
#: Second spawn-key element of a chunk's realism generator.
REALISM_STREAM = 1


@dataclass(frozen=True)
class CollectConfig:
    """One collection job.

    Attributes:
        mode: ``unsupervised`` (the paper's random walk) or ``expert`` (supervised protocol).
        good: good records wanted in all.
        seed: the job's seed (>= 0); chunk ``i`` uses its ``i``-th spawned child.
        chunk_good: good records per chunk, and so per shard.
        horizon: unsupervised: confirmation horizon ``H`` (the paper's 5).
        reset_at_goal: unsupervised: reset at the goal end, discarding unconfirmed decisions.
        depth: expert: moves looked ahead.
        north_reset: expert: reset after this many consecutive decisions in sector N.
        goal_bearing_deg: the goal, degrees clockwise from north.
        max_decisions_per_good: a chunk gives up (a world with no room to move)
            after this many decisions per good record it was asked for.
        compression: Parquet codec of the shards.
        realism: sensor and motion realism profile (:class:`selfnav.sim.realism.Realism`):
            noisy scans, skew, compass errors, slip and latency, drawn from a
            generator of their own; ``none`` (the perfect robot) leaves the records
            exactly as without it.
    """

    mode: str = field(default="unsupervised", metadata={"choices": MODES})
    good: int = 10_000
    seed: int = 0
    chunk_good: int = DEFAULT_CHUNK_GOOD
    horizon: int = PaperRules.horizon
    reset_at_goal: bool = PaperRules.reset_at_goal
    depth: int = ExpertConfig.depth
    north_reset: int = 5
    goal_bearing_deg: float = 0.0
    max_decisions_per_good: int = 1000
    compression: str = "zstd"
    realism: str = field(default="none", metadata={"choices": PROFILES})

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"unknown mode {self.mode!r}: expected one of {', '.join(MODES)}")
        for name in ("good", "chunk_good", "max_decisions_per_good"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value <= 0:
                raise ValueError(f"{name} must be a whole number > 0, got {value!r}")
            if value > INT64_MAX:
                raise ValueError(f"{name} must be at most {INT64_MAX}, got {value}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)):
            raise ValueError(f"seed must be a whole number, got {self.seed!r}")
        if self.seed < 0:
            raise ValueError(f"seed must be >= 0, got {self.seed}")
        if self.seed > INT64_MAX:
            raise ValueError(
                f"seed must be at most {INT64_MAX} (records store it as int64), got {self.seed}"
            )
        if not math.isfinite(self.goal_bearing_deg):
            raise ValueError(f"goal_bearing_deg must be finite, got {self.goal_bearing_deg!r}")
        PaperRules(self.horizon, self.reset_at_goal)
        ExpertConfig(self.depth)
        if self.north_reset < 0:
            raise ValueError(f"north_reset must be >= 0, got {self.north_reset}")
        if self.realism not in PROFILES:
            raise ValueError(
                f"unknown realism {self.realism!r}: expected one of {', '.join(PROFILES)}"
            )

    @property
    def source(self) -> str:
        """The records' ``source`` column."""
        return "unsupervised" if self.mode == "unsupervised" else "expert"

    def chunk_targets(self) -> list[int]:
        """Good records each chunk collects: ``chunk_good`` each, the last one the rest."""
        full, rest = divmod(self.good, self.chunk_good)
        return [self.chunk_good] * full + ([rest] if rest else [])

    def options(self) -> dict[str, Any]:
        """Everything besides world, mode, seed and sizes that changes the records."""
        common: dict[str, Any] = {"goal_bearing_deg": float(self.goal_bearing_deg)}
        if self.realism != "none":  # absent for the perfect robot: its jobs are unchanged
            common["realism"] = self.realism
        if self.mode == "unsupervised":
            return {**common, "horizon": int(self.horizon), "reset_at_goal": self.reset_at_goal}
        return {**common, "depth": int(self.depth), "north_reset": int(self.north_reset)}


def chunk_rng(seed: int, index: int) -> np.random.Generator:
    """The generator of chunk ``index``: the ``index``-th child of ``SeedSequence(seed)``."""
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(index,))))


def realism_rng(seed: int, index: int) -> np.random.Generator:
    """The generator of chunk ``index``'s realism (noise, slips), apart from its walk's."""
    key = (index, REALISM_STREAM)
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=key)))


def shard_name(index: int) -> str:
    """Name of chunk ``index``'s shard (without suffix)."""
    return f"part-{index:06d}"
