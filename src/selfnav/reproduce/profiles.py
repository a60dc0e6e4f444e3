"""How big a reproduction is: data, training and evaluation budgets, one dataclass each profile.

``paper`` is the paper's protocol (20,000 images per decision, its training
profile, 9,999 decisions, 5 seeds); ``quick`` runs every step of it in a few
minutes on two cores; ``smoke`` is the tiny budget the test suite uses.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

#: The paper's training-bias sweep (percent) and output-bias sweep (x).
PAPER_BIASES = (0, 10, 20, 30, 40, 50, 60, 70, 80, 90)
PAPER_OUTPUT_BIASES = (0.0, 0.05, 0.1, 0.15, 0.2, 0.25)


@dataclass(frozen=True)
class ReproduceProfile:
    """Budgets of one reproduction.

    Attributes:
        name: the profile's name.
        world_seed: seed of the default arena used for collection and evaluation.
        unsupervised_good: good records the random walk collects.
        expert_good: good records the expert collects (the supervised benchmark's data).
        chunk_good: good records per collection chunk (shard); part of the data's identity.
        per_decision: training-set images per decision (the paper's 20,000).
        train_profile: ``selfnav.model.training`` profile name (``paper`` or ``quick``).
        epochs: overrides the training profile's epochs (``None``: keep).
        learning_rate: overrides its learning rate (``None``: keep).
        batch_size: overrides its mini-batch (``None``: keep).
        threads: torch threads per training; fixed so weights do not depend on
            ``--workers`` (trainings run side by side instead).
        train_seeds: networks trained per setting (seeds 0..n-1); each is evaluated
            on every evaluation seed and the rows pool all runs.
        decisions: moves per evaluation run (the paper's 9,999).
        seeds: evaluation runs (seeds 0..n-1) per network and setting.
        biases: training biases, percent (2x67).
        output_biases: output biases ``x`` (1x67).
        expert_depth: the expert's look-ahead, moves (collection and evaluation).
        unseen_worlds: also evaluate every controller on this many unseen worlds
            (0: only the training world, as the paper did).
    """

    name: str = "custom"
    world_seed: int = 0
    unsupervised_good: int = 200_000
    expert_good: int = 154_000
    chunk_good: int = 10_000
    per_decision: int = 20_000
    train_profile: str = "paper"
    epochs: int | None = None
    learning_rate: float | None = None
    batch_size: int | None = None
    threads: int = 1
    train_seeds: int = 1
    decisions: int = 9999
    seeds: int = 5
    biases: tuple[float, ...] = PAPER_BIASES
    output_biases: tuple[float, ...] = PAPER_OUTPUT_BIASES
    expert_depth: int = 4
    unseen_worlds: int = 0
    notes: dict[str, str] = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        for name in (
            "unsupervised_good",
            "expert_good",
            "chunk_good",
            "per_decision",
            "threads",
            "train_seeds",
            "decisions",
            "seeds",
            "expert_depth",
        ):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
                raise ValueError(f"profile {name} must be a whole number > 0, got {value!r}")
        if self.unseen_worlds < 0:
            raise ValueError(f"profile unseen_worlds must be >= 0, got {self.unseen_worlds}")
        from selfnav.model.training import PROFILES as TRAIN_PROFILES

        if self.train_profile not in TRAIN_PROFILES:
            raise ValueError(
                f"profile train_profile must be one of {', '.join(TRAIN_PROFILES)}, "
                f"got {self.train_profile!r}"
            )
        if not self.biases or any(not 0 <= b <= 100 for b in self.biases):
            raise ValueError(f"profile biases must be percentages in 0..100, got {self.biases}")
        if not self.output_biases or any(
            not (math.isfinite(x) and 0 <= x <= 0.5) for x in self.output_biases
        ):
            raise ValueError(
                f"profile output_biases must be numbers in 0..0.5, got {self.output_biases}"
            )

    def replace(self, **changes: Any) -> ReproduceProfile:
        """A copy with fields changed (``None`` values are ignored)."""
        return dataclasses.replace(self, **{k: v for k, v in changes.items() if v is not None})

    def to_dict(self) -> dict[str, Any]:
        out = dataclasses.asdict(self)
        out.pop("notes")
        out["biases"] = list(self.biases)
        out["output_biases"] = list(self.output_biases)
        return out


PROFILES: dict[str, ReproduceProfile] = {
    "paper": ReproduceProfile(name="paper"),
    "quick": ReproduceProfile(
        name="quick",
        unsupervised_good=40_000,
        expert_good=20_000,
        chunk_good=10_000,
        per_decision=2_000,
        train_profile="quick",
        epochs=6,
        decisions=2_000,
        seeds=2,
    ),
    "smoke": ReproduceProfile(
        name="smoke",
        unsupervised_good=4_000,
        expert_good=4_000,
        chunk_good=2_000,
        per_decision=100,
        train_profile="quick",
        epochs=1,
        batch_size=32,
        decisions=60,
        seeds=1,
        expert_depth=2,
    ),
}


def get_profile(name: str, **overrides: Any) -> ReproduceProfile:
    """A named profile with some fields replaced."""
    if name not in PROFILES:
        raise ValueError(f"unknown profile {name!r}: expected one of {', '.join(PROFILES)}")
    return PROFILES[name].replace(**overrides)


def parse_setting(text: str) -> tuple[str, Any]:
    """``FIELD=VALUE`` for ``--set``: the value parsed as the field's type."""
    name, sep, raw = text.partition("=")
    name = name.strip().replace("-", "_")
    fields = {f.name: f for f in dataclasses.fields(ReproduceProfile) if f.name != "notes"}
    if not sep or name not in fields:
        raise ValueError(
            f"--set expects FIELD=VALUE with FIELD one of {', '.join(sorted(fields))}, got {text!r}"
        )
    default = getattr(PROFILES["paper"], name)
    raw = raw.strip()
    try:
        if isinstance(default, tuple):
            value: Any = tuple(float(v) for v in raw.split(",") if v.strip())
        elif name in ("epochs", "batch_size"):
            value = int(raw)
        elif name == "learning_rate":
            value = float(raw)
        elif isinstance(default, bool):
            value = raw.lower() in ("1", "true", "yes")
        elif isinstance(default, int):
            value = int(raw.replace("_", ""))
        elif isinstance(default, float):
            value = float(raw)
        else:
            value = raw
    except ValueError:
        raise ValueError(f"--set {name}: cannot read {raw!r} as {type(default).__name__}") from None
    return name, value
