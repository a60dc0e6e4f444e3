"""What the paper ran, as steps: its two data sets, thirteen networks and their evaluations.

* Data: the unsupervised random walk (the robot's own labels) and the expert
  standing in for the paper's human operator (the supervised benchmark).
* Experiment 1, training bias (2x67): one network per bias ``b`` in 0..90 %,
  evaluated with plain argmax; benchmark: a supervised 2x67 network.
* Experiment 2, output bias (1x67): one collision-avoidance network, evaluated
  with each output bias ``x`` in 0..0.25; benchmark: a supervised 1x67 network.
* References in the same tables: expert, random, VFH, potential field.

Each *row* of the report is one controller with its settings; its figures pool
every evaluation step of the row (training seeds x evaluation seeds x worlds).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from selfnav.reproduce.profiles import ReproduceProfile
from selfnav.reproduce.runner import Step
from selfnav.reproduce.suite_step import suite_step

BASELINES = ("expert", "random", "vfh", "potential-field")
EXPERIMENTS = ("training_bias", "output_bias", "baseline")


@dataclass
class Row:
    """One line of the report's tables.

    Attributes:
        id: stable identifier, e.g. ``training_bias/30`` or ``supervised/2x67``.
        experiment: ``training_bias``, ``output_bias`` or ``baseline``.
        controller: what drives: ``cnn`` or a built-in controller's name.
        label: readable name.
        settings: what distinguishes the row (image, training set, bias...).
        evaluations: the evaluation steps whose runs it pools.
        models: the training steps of its networks (empty for built-ins).
    """

    id: str
    experiment: str
    controller: str
    label: str
    settings: dict[str, Any]
    evaluations: list[Step] = field(default_factory=list)
    models: list[Step] = field(default_factory=list)


@dataclass
class Plan:
    """Every step of a reproduction and the rows they make up."""

    profile: ReproduceProfile
    data: dict[str, Step]
    rows: list[Row]
    #: Steps beside the paper's rows: the generalisation table (its own files, not in
    #: results.json; :mod:`selfnav.reproduce.suite_step`).
    extra: list[Step] = field(default_factory=list)

    def steps(self) -> list[Step]:
        """Data first, then networks (they unlock most work), then evaluations."""
        models = {m.key: m for r in self.rows for m in r.models}
        evals = [e for r in self.rows for e in r.evaluations]
        return [*self.data.values(), *models.values(), *evals, *self.extra]

    def row(self, row_id: str) -> Row | None:
        return next((r for r in self.rows if r.id == row_id), None)


def _fmt(value: float) -> str:
    return f"{float(value):g}"


def data_step(profile: ReproduceProfile, mode: str) -> Step:
    """Collection of ``unsupervised`` or ``expert`` records in the profile's world."""
    good = profile.unsupervised_good if mode == "unsupervised" else profile.expert_good
    config: dict[str, Any] = {
        "world_seed": profile.world_seed,
        "mode": mode,
        "good": good,
        "seed": 0,
        "chunk_good": min(profile.chunk_good, good),
    }
    if mode == "expert":
        config["depth"] = profile.expert_depth
    return Step("collect", f"collect {mode} x{good}", config, inline=True)


def train_step(
    profile: ReproduceProfile,
    data: Step,
    name: str,
    image: str,
    kind: str,
    source: str,
    seed: int,
    bias_percent: float = 0.0,
) -> Step:
    """One network: training set (kind, bias, size, seed) and training profile."""
    overrides = {
        "epochs": profile.epochs,
        "learning_rate": profile.learning_rate,
        "batch_size": profile.batch_size,
        "threads": profile.threads,
        "seed": seed,
    }
    config = {
        "name": name,
        "image": image,
        "kind": kind,
        "source": source,
        "bias_percent": float(bias_percent),
        "per_decision": profile.per_decision,
        "downsampling": "stride",
        "seed": seed,
        "train_profile": profile.train_profile,
        "train_overrides": {k: v for k, v in overrides.items() if v is not None},
        # The sweeps' engine (issue 13): compiled loops, about 3x autograd's speed; in the key.
        "engine": "handwritten",
    }
    return Step("train", f"train {name} seed {seed}", config, (data,))


def eval_steps(
    profile: ReproduceProfile,
    name: str,
    controller: str,
    options: dict[str, Any],
    model: Step | None = None,
) -> list[Step]:
    """One step per evaluation seed and world: the paper's protocol for one controller."""
    steps = []
    for world in range(1 + profile.unseen_worlds):
        for seed in range(profile.seeds):
            config = {
                "controller": controller,
                "options": options,
                "world_seed": profile.world_seed,
                "world": world,
                "seed": seed,
                "decisions": profile.decisions,
                "goal_bearing_deg": 0.0,
            }
            deps = (model,) if model is not None else ()
            where = f" world {world}" if world else ""
            steps.append(Step("evaluate", f"evaluate {name} seed {seed}{where}", config, deps))
    return steps


def _cnn_row(
    profile: ReproduceProfile,
    row_id: str,
    experiment: str,
    label: str,
    settings: dict[str, Any],
    models: list[Step],
    options: dict[str, Any],
) -> Row:
    evals = [e for m in models for e in eval_steps(profile, label, "cnn", options, m)]
    return Row(row_id, experiment, "cnn", label, settings, evals, models)


def _supervised_row(profile: ReproduceProfile, expert: Step, image: str, experiment: str) -> Row:
    """An experiment's benchmark: networks on ``image`` trained on the expert's data."""
    models = [
        train_step(profile, expert, f"supervised {image}", image, "supervised", "expert", s)
        for s in range(profile.train_seeds)
    ]
    settings = {"image": image, "training_set": "supervised", "source": "expert"}
    return _cnn_row(
        profile, f"supervised/{image}", experiment, f"supervised, {image}", settings, models, {}
    )


def plan(profile: ReproduceProfile) -> Plan:
    """The steps and rows of both experiments and the reference controllers."""
    data = {m: data_step(profile, m) for m in ("unsupervised", "expert")}
    seeds = range(profile.train_seeds)
    rows: list[Row] = []

    rows.append(_supervised_row(profile, data["expert"], "2x67", "training_bias"))
    for b in profile.biases:
        models = [
            train_step(
                profile,
                data["unsupervised"],
                f"training bias {_fmt(b)} %",
                "2x67",
                "biased",
                "unsupervised",
                s,
                bias_percent=b,
            )
            for s in seeds
        ]
        rows.append(
            _cnn_row(
                profile,
                f"training_bias/{_fmt(b)}",
                "training_bias",
                f"unsupervised, training bias {_fmt(b)} %",
                {"image": "2x67", "training_set": "biased", "bias_percent": float(b)},
                models,
                {},
            )
        )

    rows.append(_supervised_row(profile, data["expert"], "1x67", "output_bias"))
    avoid = [
        train_step(
            profile,
            data["unsupervised"],
            "collision avoidance 1x67",
            "1x67",
            "collision-avoidance",
            "unsupervised",
            s,
        )
        for s in seeds
    ]
    for x in profile.output_biases:
        rows.append(
            _cnn_row(
                profile,
                f"output_bias/{_fmt(x)}",
                "output_bias",
                f"unsupervised, output bias x = {_fmt(x)}",
                {"image": "1x67", "training_set": "collision-avoidance", "output_bias": float(x)},
                avoid,
                {"output_bias": float(x)},
            )
        )

    for name in BASELINES:
        options: dict[str, Any] = {"depth": profile.expert_depth} if name == "expert" else {}
        rows.append(
            Row(
                f"baseline/{name}",
                "baseline",
                name,
                name,
                dict(options),
                eval_steps(profile, name, name, options),
            )
        )
    return Plan(profile, data, rows, [suite_step(profile.name, rows)])
