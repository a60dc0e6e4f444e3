"""What each kind of reproduction step does: collect records, train a network, run one evaluation.

Every task reads only its configuration and its inputs' directories and writes
only into ``out`` (a temporary directory the runner publishes), so it can run in
any process and its output depends on nothing else. ``context`` carries how to
run (workers, backend), never what to compute.
"""

from __future__ import annotations

import dataclasses
import json
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from selfnav import atomic
from selfnav.reproduce.runner import Batching, Task
from selfnav.sim.world import World

MODEL_DIR = "model"
RUN_FILE = "run.json"
TRAJECTORY_FILE = "trajectory.npz"


@lru_cache(maxsize=4)
def world_for(seed: int) -> World:
    """The default arena of a seed (generated once per process)."""
    return World.generate(seed=seed)


def collect_task(config: dict[str, Any], inputs: list[Path], out: Path, context: dict) -> dict:
    """Collect records into ``out/`` (resuming the shards a killed run left there)."""
    from selfnav.collection import CollectConfig, collect
    from selfnav.data.records import read_manifest

    options = dict(config)
    world = world_for(int(options.pop("world_seed")))
    job = CollectConfig(**options)
    resume = read_manifest(out) is not None
    summary = collect(
        world,
        job,
        out,
        workers=int(context.get("workers", 1)),
        resume=resume,
        backend=str(context.get("backend", "local")),
        address=context.get("address"),
        progress=bool(context.get("progress", False)),
    )
    return {
        "good": summary.good,
        "records": summary.records,
        "chunks": summary.chunks,
        "resumed_chunks": summary.resumed,
        "folders": summary.folders,
        "counts": summary.counts,
    }


def _fill_empty_folders(index, quotas: dict[str, int]) -> tuple[dict[str, int], list[str]]:
    """Move the quota of folders with no record at all to the same decision's other folders.

    ``build_training_set`` refuses a folder with a quota and nothing to augment
    from; a small expert collection can leave e.g. ``S_STRAIGHT`` empty (the
    expert seldom drives straight while facing away from the goal). The images
    per decision stay as asked; the move is reported.
    """
    from selfnav.vocabulary import DECISIONS, SECTORS, folder_name

    present = set(np.char.add(np.char.add(index.sector.astype(str), "_"), index.decision))
    quotas = dict(quotas)
    moved = []
    for decision in DECISIONS:
        names = [folder_name(s, decision) for s in SECTORS]
        empty = [n for n in names if quotas.get(n, 0) and n not in present]
        full = [n for n in names if n in present]
        if not empty or not full:
            continue
        spare = sum(quotas.pop(n) for n in empty)
        for n in empty:
            quotas[n] = 0
        base, extra = divmod(spare, len(full))
        for i, n in enumerate(full):
            quotas[n] = quotas.get(n, 0) + base + (1 if i < extra else 0)
        moved.extend(empty)
    return quotas, moved


def _training_set(config: dict[str, Any], index, rows: int):
    """The training set a train step's configuration draws from opened records."""
    from selfnav.data.training_sets import build_training_set, folder_quotas

    quotas = folder_quotas(config["kind"], config["bias_percent"], config["per_decision"])
    quotas, moved = _fill_empty_folders(index, quotas)
    data = build_training_set(
        index,
        rows=rows,
        kind=config["kind"],
        bias_percent=config["bias_percent"],
        per_decision=config["per_decision"],
        seed=config["seed"],
        sources=(config["source"],),
        downsampling=config["downsampling"],
        quotas=quotas,
    )
    return data, moved


def _spec_and_training(config: dict[str, Any]):
    from selfnav.model.spec import ModelSpec
    from selfnav.model.training import profile

    spec = ModelSpec.from_image_type(config["image"], downsampling=config["downsampling"])
    return spec, profile(config["train_profile"], **config["train_overrides"])


def _save_trained(config: dict[str, Any], data, moved: list[str], result, spec, train_config, out):
    """Write one network's model directory and return its step summary."""
    from selfnav.model.training import save_result

    model = save_result(
        result,
        data,
        spec,
        out / MODEL_DIR,
        train_config,
        extra_metadata={"reproduce": {"empty_folders_moved": moved, "name": config["name"]}},
    )
    t = json.loads((model / "model.json").read_text())["training"]
    return {
        "images": len(data),
        "augmented": int(data.augmented.sum()),
        "empty_folders_moved": moved,
        "counts": data.counts,
        "final_train_accuracy": t["final_train_accuracy"],
        "final_val_accuracy": t["final_val_accuracy"],
        # A batch's share per network (``seconds`` is the whole batch's there).
        "train_seconds": t.get("seconds_per_network", t["seconds"]),
        "trained_with": t.get("group_size", 1),
    }


def train_task(config: dict[str, Any], inputs: list[Path], out: Path, context: dict) -> dict:
    """Draw the training set from the input records and train one network into ``out/model``."""
    from selfnav.data.training_sets import open_records
    from selfnav.model.training import train

    (records_dir,) = inputs
    spec, train_config = _spec_and_training(config)
    data, moved = _training_set(config, open_records(records_dir, (config["source"],)), spec.rows)
    result = train(data, spec, train_config, engine=config["engine"])
    return _save_trained(config, data, moved, result, spec, train_config, out)


def train_batch_key(config: dict[str, Any]) -> str:
    """Train steps with equal keys step in lockstep (``train_group``): same network shape,
    set size and training settings; the data, kind, bias and seed may differ."""
    overrides = {k: v for k, v in config["train_overrides"].items() if k != "seed"}
    names = ("image", "downsampling", "per_decision", "train_profile", "engine")
    shared = [config[k] for k in names]
    return json.dumps([*shared, overrides], sort_keys=True)


def train_batch_task(
    configs: list[dict[str, Any]], inputs: list[list[Path]], outs: list[Path], context: dict
) -> list[dict]:
    """Several train steps at once: each set drawn as alone (records opened once per
    directory), the networks trained together by :func:`~selfnav.model.training.train_group`
    (bit-identical to training each alone), each saved into its own ``out/model``."""
    from selfnav.data.training_sets import open_records
    from selfnav.model.training import train_group

    trainings = [_spec_and_training(c) for c in configs]
    indexes: dict[tuple[Path, str], Any] = {}
    drawn = []
    for config, (records_dir,), (spec, _) in zip(configs, inputs, trainings, strict=True):
        where = (records_dir, config["source"])
        if where not in indexes:
            indexes[where] = open_records(records_dir, (config["source"],))
        drawn.append(_training_set(config, indexes[where], spec.rows))
    indexes.clear()
    # Sets of one size step together (the key fixes the size, unless folders ran dry).
    by_size: dict[int, list[int]] = {}
    for i, (data, _) in enumerate(drawn):
        by_size.setdefault(len(data), []).append(i)
    summaries: dict[int, dict] = {}
    for members in by_size.values():
        spec = trainings[members[0]][0]
        results = train_group(
            [drawn[i][0] for i in members],
            spec,
            [trainings[i][1] for i in members],
            engine=configs[members[0]]["engine"],
        )
        for i, result in zip(members, results, strict=True):
            data, moved = drawn[i]
            summaries[i] = _save_trained(
                configs[i], data, moved, result, spec, trainings[i][1], outs[i]
            )
    return [summaries[i] for i in range(len(configs))]


def _evaluated(config: dict[str, Any], inputs: list[Path]) -> tuple[str, World]:
    """The controller (a trained network's folder for ``cnn``) and world of an evaluate step."""
    from selfnav.evaluation.protocol import UNSEEN_WORLD_SEED

    controller = config["controller"]
    if controller == "cnn":
        (trained,) = inputs
        controller = str(trained / MODEL_DIR)
    world_index = int(config.get("world", 0))
    world_seed = int(config["world_seed"]) if world_index == 0 else UNSEEN_WORLD_SEED + world_index
    return controller, world_for(world_seed)


def _save_run(world: World, result, out: Path) -> dict:
    run = {"world_id": world.world_id, "seed": result.seed, **result.metrics.to_dict()}
    atomic.write_json(out / RUN_FILE, run, sort_keys=True)
    # The scans would make each run tens of MB; the path is what the figures need.
    slim = dataclasses.replace(result.trajectory, scans=np.empty((0, 0), np.float32))
    slim.save(out / TRAJECTORY_FILE)
    return {"seconds_driving": round(result.seconds, 3)}


def evaluate_task(config: dict[str, Any], inputs: list[Path], out: Path, context: dict) -> dict:
    """One seed of the paper's protocol on one world; writes run.json and trajectory.npz."""
    from selfnav.evaluation.protocol import run_one

    controller, world = _evaluated(config, inputs)
    result = run_one(
        controller,
        dict(config["options"]),
        world,
        int(config["seed"]),
        int(config["decisions"]),
        float(config.get("goal_bearing_deg", 0.0)),
    )
    return _save_run(world, result, out)


def evaluate_batch_key(config: dict[str, Any]) -> str:
    """Evaluate steps with equal keys (and inputs: the same network) run in lockstep:
    the same controller, options, decisions and goal; seed and world may differ."""
    return json.dumps(
        {k: v for k, v in config.items() if k not in ("seed", "world")}, sort_keys=True
    )


def evaluate_batch_task(
    configs: list[dict[str, Any]], inputs: list[list[Path]], outs: list[Path], context: dict
) -> list[dict]:
    """Several seeds and worlds of one controller driven together
    (:func:`~selfnav.evaluation.protocol.run_together`: each run exactly as alone), each
    saved as :func:`evaluate_task` saves it."""
    from selfnav.evaluation.protocol import run_together

    evaluated = [_evaluated(c, i) for c, i in zip(configs, inputs, strict=True)]
    controller = evaluated[0][0]
    if any(c != controller for c, _ in evaluated):
        raise ValueError("an evaluate batch needs one controller")
    worlds = list({w.world_id: w for _, w in evaluated}.values())
    where = {w.world_id: k for k, w in enumerate(worlds)}
    runs = [
        (where[w.world_id], int(c["seed"])) for c, (_, w) in zip(configs, evaluated, strict=True)
    ]
    first = configs[0]
    results = run_together(
        controller,
        dict(first["options"]),
        worlds,
        runs,
        int(first["decisions"]),
        float(first.get("goal_bearing_deg", 0.0)),
    )
    return [_save_run(w, r, out) for (_, w), r, out in zip(evaluated, results, outs, strict=True)]


TASKS: dict[str, Task] = {"collect": collect_task, "train": train_task, "evaluate": evaluate_task}
#: Kinds whose steps may run several in one process (see ``runner.Batching``).
BATCHES: dict[str, Batching] = {
    "train": (train_batch_task, train_batch_key),
    "evaluate": (evaluate_batch_task, evaluate_batch_key),
}
