"""The "Beyond the paper" section as steps: self-training, the RL baselines, and every
controller evaluated on the training world and on unseen worlds of each layout kind.

It runs after the paper's experiments, in the same step cache, and reuses their
networks (the paper's best rows) without retraining them. Its worlds are those of
``selfnav evaluate --unseen-worlds K --layouts ...``: the training arena, unseen
arenas ``UNSEEN_WORLD_SEED + k`` and one world of each other kind at
``UNSEEN_WORLD_SEED``; self-training never drives in any of them.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

from selfnav.reproduce.plan import Plan, Row
from selfnav.reproduce.profiles import ReproduceProfile
from selfnav.reproduce.runner import Step
from selfnav.reproduce.step_kinds import MODEL_DIR
from selfnav.reproduce.suite_step import selftrain_suite_step
from selfnav.selftrain.config import TRAIN_WORLD_SEED
from selfnav.selftrain.config import profile as selftrain_profile
from selfnav.sim.layouts import KINDS

#: The paper's best self-trained rows (its own pick: bias 30 %; output bias x = 0.15).
PAPER_BEST = ("training_bias/30", "output_bias/0.15")
#: Hand-written references, in report order.
REFERENCES = ("vfh", "potential-field", "expert")
RL_ALGOS = ("ppo", "dqn")
#: The RL baselines train on this arena (``selfnav rl``'s default, no evaluation world).
RL_WORLD_SEED = TRAIN_WORLD_SEED


@dataclass(frozen=True)
class BeyondBudget:
    """How big the section is.

    Attributes:
        selftrain: ``selfnav selftrain`` profile name.
        selftrain_overrides: fields of that profile replaced (``rounds``, ``worlds_per_round``...).
        rl_steps: environment steps of each RL baseline (0: none).
        seeds: evaluation runs (seeds 0..n-1) per controller and world.
        decisions: moves per run.
        unseen_arenas: unseen box-field arenas (the paper's generator, new seeds).
        kinds: other layout kinds, one unseen world each.
    """

    selftrain: str = "full"
    selftrain_overrides: dict[str, Any] = field(default_factory=dict)
    rl_steps: int = 100_000
    seeds: int = 5
    decisions: int = 9999
    unseen_arenas: int = 10
    kinds: tuple[str, ...] = tuple(k for k in KINDS if k != "arena")

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["kinds"] = list(self.kinds)
        return out


#: The section's budget per reproduction profile (none for the test suite's ``smoke``).
BUDGETS: dict[str, BeyondBudget] = {
    "paper": BeyondBudget(),
    "quick": BeyondBudget(
        selftrain="quick",
        selftrain_overrides={
            "rounds": 2,
            "worlds_per_round": 10,  # one world of each kind
            "states_per_world": 1200,
            "eval_seeds": 1,
            "eval_decisions": 500,
        },
        rl_steps=5000,
        seeds=1,
        decisions=1000,
        unseen_arenas=1,
    ),
}


@dataclass
class BeyondPlan:
    """The section's steps: a self-training run, RL baselines, and the rows' evaluations."""

    budget: BeyondBudget
    selftrain: Step
    rl: dict[str, Step]
    rows: list[Row]
    suite: Step

    def steps(self) -> list[Step]:
        evaluations = (e for r in self.rows for e in r.evaluations)
        return [self.selftrain, *self.rl.values(), *evaluations, self.suite]


def worlds(profile: ReproduceProfile, budget: BeyondBudget) -> list[tuple[str, str, int]]:
    """``(group, kind, seed)`` of every world: ``training``, then unseen ones by kind."""
    from selfnav.evaluation.protocol import UNSEEN_WORLD_SEED

    out = [("training", "arena", profile.world_seed)]
    out += [("arena", "arena", UNSEEN_WORLD_SEED + k) for k in range(budget.unseen_arenas)]
    out += [(kind, kind, UNSEEN_WORLD_SEED) for kind in budget.kinds]
    return out


def _evaluations(
    profile: ReproduceProfile,
    budget: BeyondBudget,
    label: str,
    controller: str,
    options: dict[str, Any],
    model: tuple[Step, str] | None = None,
) -> list[Step]:
    """One step per world and seed; ``model``: the step holding the network, and where."""
    steps = []
    for group, kind, world_seed in worlds(profile, budget):
        for seed in range(budget.seeds):
            config = {
                "controller": controller,
                "model": None if model is None else model[1],
                "options": options,
                "group": group,
                "kind": kind,
                "world_seed": world_seed,
                "seed": seed,
                "decisions": budget.decisions,
            }
            deps = () if model is None else (model[0],)
            name = f"beyond: evaluate {label} on {kind} {world_seed} seed {seed}"
            steps.append(Step("beyond-evaluate", name, config, deps))
    return steps


def beyond_plan(
    profile: ReproduceProfile, paper: Plan, budget: BeyondBudget, with_rl: bool
) -> BeyondPlan:
    """The section's rows, in report order; ``with_rl``: the RL task is available."""
    overrides = {**budget.selftrain_overrides, "seed": 0}
    config = selftrain_profile(budget.selftrain, **overrides).to_dict()
    # The whole config is in the key, so a change of the profile's defaults reruns it.
    selftrain = Step(
        "selftrain",
        f"beyond: selftrain --profile {budget.selftrain}",
        {"profile": budget.selftrain, "overrides": overrides, "config": config},
        inline=True,
    )
    rows: list[Row] = []

    def add(row_id: str, label: str, controller: str, options: dict, model=None) -> None:
        evals = _evaluations(profile, budget, label, controller, options, model)
        models = [model[0]] if model is not None else []
        rows.append(Row(row_id, "beyond", controller, label, dict(options), evals, models))

    for row_id in PAPER_BEST:
        row = paper.row(row_id)
        if row is not None and row.models:
            options = row.evaluations[0].config["options"]
            add(row_id, row.label, "model", options, (row.models[0], MODEL_DIR))
    for k in range(config["rounds"]):
        where = (selftrain, f"rounds/round-{k:02d}")
        add(f"selftrain/round-{k}", f"self-trained, round {k}", "model", {}, where)
    add("selftrain/shield", "self-trained + shield", "model", {"shield": True}, (selftrain, "."))
    rl: dict[str, Step] = {}
    if with_rl and budget.rl_steps:
        for algo in RL_ALGOS:
            rl[algo] = Step(
                "rl",
                f"beyond: rl --algo {algo} --steps {budget.rl_steps}",
                {"algo": algo, "steps": budget.rl_steps, "seed": 0, "world_seed": RL_WORLD_SEED},
            )
            add(f"rl/{algo}", algo.upper(), "model", {}, (rl[algo], "."))
    for name in REFERENCES:
        options = {"depth": profile.expert_depth} if name == "expert" else {}
        add(f"baseline/{name}", name, name, options)
    suite = selftrain_suite_step(profile.name, selftrain)
    return BeyondPlan(budget, selftrain, rl, rows, suite)
