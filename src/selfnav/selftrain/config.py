"""What a self-training run does: rounds, horizon, worlds, states, training, evaluation.

Two profiles: ``quick`` (under 10 minutes on 2 cores) and ``full`` (under 30).
Everything a run's result depends on is in :class:`SelfTrainConfig`, written into
``selftrain.json``; resuming refuses a directory made with another config.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
from typing import Any

from selfnav.data.images import Downsample
from selfnav.model.spec import MAX_MEMBERS, DecisionRule
from selfnav.model.training import TrainConfig
from selfnav.sim.branching import MAX_SAFETY_HORIZON
from selfnav.sim.layouts import KINDS, check_kinds
from selfnav.sim.realism import PROFILES as REALISM_PROFILES

#: Training worlds are generated with seeds from here on: far from the default arena
#: (0) and from the evaluation's unseen worlds (1000 + k), so none is ever trained on.
TRAIN_WORLD_SEED = 100_000
#: The seed of the worlds each round is scored on (no evaluation or training uses it).
VALIDATION_WORLD_SEED = 50_000
#: Their kinds: an arena alone scores every round 100 % once the network finishes its
#: traverses, and then kept a full run's first round, whose offices and mazes were
#: far worse than its last round's (BENCHMARKS.md, "Self-training").
VALIDATION_KINDS: tuple[str, ...] = ("arena", "corridors", "office", "maze")
#: The kinds the profiles drive in, in turn: every kind once, then the built kinds
#: where a network trained on one world of each still failed (doorways, side rooms,
#: dead ends) again, the office and maze twice. More of their states took a quick
#: run's success on unseen offices from 7 % to 29 % and on mazes from 87 % to 94 %,
#: with the default arena's unharmed (BENCHMARKS.md, "Self-training").
TRAINING_KINDS: tuple[str, ...] = (*KINDS, "corridors", "office", "maze", "office", "maze")


@dataclass(frozen=True)
class SelfTrainConfig:
    """One self-training run.

    Attributes:
        rounds: ``K``: round 0 labels states of a random walk; round k >= 1 those the
            network of round k - 1 visits.
        horizon: ``H`` of the branching labels.
        safety_horizon: ``S`` >= ``H``: a move is labelled safe only if ``S`` more
            moves can follow it without a collision (None: ``H``). Progress is still
            searched ``H`` moves deep. Deeper safety is cheap (a clear lap ends the
            search) and sees the office's desk nooks that 7 moves miss.
        seed: seeds worlds, driving and training.
        image: ``2x67`` (compass row and lidar) or ``1x67``.
        downsampling: how the image's 67 pixels take the 667 beams: ``stride`` (every
            10th, the paper's and the profiles') or ``min`` (the nearest of each 10, so
            a door jamb or a desk corner between two sampled beams still shows; better
            offices at equal training, not yet in a full run: BENCHMARKS.md).
        worlds_per_round: generated worlds per round (one chunk each), layout kinds
            in turn from ``layouts`` (one of each of :data:`TRAINING_KINDS` by default).
        states_per_world: decisions driven (and labelled) in each.
        layouts: world kinds trained on, in turn (:data:`selfnav.sim.layouts.KINDS`; a
            kind named twice gets twice the worlds): :data:`TRAINING_KINDS` by default,
            so rooms, corridors, mazes and posts are seen as well as box fields.
        epsilon: share of random moves while the network drives.
        random_episode: moves per random-walk episode in round 0 (from random poses).
        policy_starts: ``anywhere`` or ``zones``: where a driven robot starts again.
            Anywhere: since the built layouts' zones are fair (in the open), zone starts
            no longer show the network the cramped spots it must escape; on fair
            worlds, full runs of three seeds finished more office traverses from
            anywhere (52 % against 42 % on average; BENCHMARKS.md, "Fair start zones").
        train: the training settings (round 0: a fresh network).
        warm_epochs: epochs of rounds k >= 1, which start from round k - 1's network and
            train on every round's states so far (0: a fresh network, ``train.epochs``).
        rule: the decision rule written into the model.
        eval_seeds, eval_decisions: each round's score on each validation world.
        ensemble: networks trained each round on the same states (seeds ``train.seed``
            + 0, 1, ...), kept as one model that averages their logits (1: one network).
        realism: sensor realism profiles (:data:`selfnav.sim.realism.PROFILES`) the
            training images are read with, world by world in turn: the network learns
            from noisy scans and headings while its labels stay exact (the simulator's
            true state). ``("none",)``: perfect sensors.
    """

    rounds: int = 3
    horizon: int = 5
    safety_horizon: int | None = None
    seed: int = 0
    image: str = "2x67"
    downsampling: Downsample = "stride"
    worlds_per_round: int = len(TRAINING_KINDS)
    states_per_world: int = 12_000
    layouts: tuple[str, ...] = TRAINING_KINDS
    epsilon: float = 0.1
    random_episode: int = 30
    policy_starts: str = "anywhere"
    train: TrainConfig = field(
        default_factory=lambda: TrainConfig(
            learning_rate=2e-3,
            epochs=5,
            batch_size=256,
            optimizer="adam",
            validation_fraction=0.1,
        )
    )
    warm_epochs: int = 2
    rule: DecisionRule = field(default_factory=lambda: DecisionRule(safe_threshold=0.98))
    eval_seeds: int = 3
    eval_decisions: int = 3000
    ensemble: int = 1
    realism: tuple[str, ...] = ("none",)

    def __post_init__(self) -> None:
        if self.rounds < 1:
            raise ValueError(f"rounds must be >= 1, got {self.rounds}")
        if not 1 <= self.horizon <= 12:
            raise ValueError(f"horizon must be in 1..12, got {self.horizon}")
        deepest = MAX_SAFETY_HORIZON
        if self.safety_horizon is not None and not self.horizon <= self.safety_horizon <= deepest:
            raise ValueError(
                f"safety_horizon must be in {self.horizon}..{deepest} (horizon..), "
                f"got {self.safety_horizon}"
            )
        if self.worlds_per_round < 1 or self.states_per_world < 100:
            raise ValueError("need worlds_per_round >= 1 and states_per_world >= 100")
        if not check_kinds(self.layouts, "layouts"):
            raise ValueError("layouts: need at least one world kind")
        if not 0.0 <= self.epsilon <= 1.0:
            raise ValueError(f"epsilon must be in 0..1, got {self.epsilon}")
        if self.image not in ("1x67", "2x67"):
            raise ValueError(f"image must be 1x67 or 2x67, got {self.image!r}")
        if self.downsampling not in ("stride", "min"):
            raise ValueError(f"downsampling must be stride or min, got {self.downsampling!r}")
        if self.eval_seeds < 1 or self.eval_decisions < 1:
            raise ValueError("eval_seeds and eval_decisions must be >= 1")
        if not 1 <= self.ensemble <= MAX_MEMBERS:
            raise ValueError(f"ensemble must be in 1..{MAX_MEMBERS}, got {self.ensemble}")
        names = (self.realism,) if isinstance(self.realism, str) else tuple(self.realism)
        object.__setattr__(self, "realism", names)
        unknown = [r for r in self.realism if r not in REALISM_PROFILES]
        if not self.realism or unknown:
            raise ValueError(
                f"realism: need one or more of {', '.join(REALISM_PROFILES)}, got "
                f"{list(self.realism)!r}"
            )

    def with_seed(self, seed: int) -> SelfTrainConfig:
        """The same run with another seed (the training seed follows it)."""
        return replace(self, seed=int(seed), train=replace(self.train, seed=int(seed)))

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["layouts"] = list(self.layouts)
        # Written only when set: older runs keep their config (``--resume``, reproduce's
        # cached steps).
        if self.downsampling == "stride":
            del out["downsampling"]
        if self.safety_horizon is None:
            del out["safety_horizon"]
        if self.ensemble == 1:
            del out["ensemble"]
        out["realism"] = list(self.realism)
        if self.realism == ("none",):
            del out["realism"]
        return out

    def realism_of(self, world_index: int) -> str:
        """The sensor realism profile world ``world_index`` of a round is read with."""
        return self.realism[world_index % len(self.realism)]

    def world_of(self, round_index: int, world_index: int) -> tuple[str, int]:
        """Layout kind and generator seed of one round's world."""
        kind = self.layouts[world_index % len(self.layouts)]
        seed = TRAIN_WORLD_SEED + 10_000 * self.seed + 100 * round_index + world_index
        return kind, seed


#: The profiles' label horizon: 7 moves ahead, not 5, gave fewer loops in side rooms
#: and dead ends and more finished office traverses on unseen worlds, the default
#: arena's kept (BENCHMARKS.md, "Self-training"), for 40-60 % more CPU.
_HORIZON = 7

#: The profiles' networks per round: three seeds of training, their logits averaged
#: (driving too). Over three run seeds of the full profile on unseen worlds it finished
#: 62 % of the office's traverses against one network's 52 %, and lifted the default
#: arena's direction from 95.2 % to 96.1 %; the quick profile's network went from 97.8 %
#: to 99.7 % success there, and from 88.7-98.7 % to 98.8-100 % on the box kinds. With
#: ``--workers 2`` two members train at once, so the quick run still takes 2-3 minutes
#: on two cores (BENCHMARKS.md, "An ensemble in the full profile").
_ENSEMBLE = 3

PROFILES = {
    "quick": SelfTrainConfig(
        rounds=2,
        horizon=_HORIZON,
        states_per_world=6_400,
        train=TrainConfig(
            learning_rate=2e-3, epochs=5, batch_size=256, optimizer="adam", validation_fraction=0.1
        ),
        eval_seeds=2,
        eval_decisions=2000,
        ensemble=_ENSEMBLE,
    ),
    "full": SelfTrainConfig(horizon=_HORIZON, ensemble=_ENSEMBLE),
}


def profile(name: str, **overrides: Any) -> SelfTrainConfig:
    """A named profile with some fields replaced (``None`` values ignored)."""
    if name not in PROFILES:
        raise ValueError(
            f"unknown selftrain profile {name!r}: expected one of {', '.join(PROFILES)}"
        )
    config = PROFILES[name]
    seed = overrides.pop("seed", None)
    config = replace(config, **{k: v for k, v in overrides.items() if v is not None})
    return config.with_seed(seed) if seed is not None else config.with_seed(config.seed)
