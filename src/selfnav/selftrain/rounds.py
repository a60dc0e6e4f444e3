"""Self-improvement rounds: drive, label what was visited by branching, retrain; K times.

Round 0 walks at random from random free poses (broad coverage, no network yet);
round k >= 1 drives the network of round k - 1, with a share ``epsilon`` of
random moves, restarting where ``policy_starts`` says (random free poses by default:
the built layouts' fair zones are in the open). Each round drives in its own generated
worlds (layout kinds in turn, seeds from :data:`~selfnav.selftrain.config.TRAIN_WORLD_SEED`,
never an evaluation world), labels every visited state with
:class:`~selfnav.sim.branching.BranchingLabeller` (the robot's own
simulated trials: no human, no planner at run time) and stores them as
``selfnav-records/2`` shards, one per world (with ``realism``, the scans and headings
stored are read as a real sensor would, while the labels stay exact). A fresh
multi-label network is then
trained on every round's states so far (the data only grows, as in DAgger),
starting from the previous round's weights, and scored on validation worlds (an
arena, corridors, an office and a maze no evaluation or training uses).

Layout of ``OUT`` (also a model directory: the last round's network)::

    OUT/model.json, weights.safetensors, curves.csv   the final network: the round
                                                      best on the validation worlds
    OUT/selftrain.json                                per round: states, labels,
                                                      training curve, evaluation
    OUT/timings.json                                  wall times (not in selftrain.json,
                                                      so equal seeds give equal files)
    OUT/data/round-KK/part-WWWW.parquet               labelled records
    OUT/rounds/round-KK/                              each round's network, round.json

Resumable like ``collect``: finished shards and rounds are kept, the rest redone;
the same seed gives the same shards, networks and ``selftrain.json`` with any
number of workers (each world is one seeded chunk; training is single-threaded
and deterministic).
"""

from __future__ import annotations

import contextlib
import json
import shutil
import tempfile
import time
from collections.abc import Callable
from concurrent.futures import FIRST_EXCEPTION, as_completed, wait
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from selfnav import atomic
from selfnav.data import records
from selfnav.data.training_sets import LabelledSet, labelled_set
from selfnav.executors import (
    BACKENDS,
    executor,
    import_ray,
    pack_directory,
    ray_connection,
    run_once,
    unpack_directory,
)
from selfnav.model.spec import ModelSpec
from selfnav.model.training import TrainConfig, TrainResult
from selfnav.selftrain.config import VALIDATION_KINDS, VALIDATION_WORLD_SEED, SelfTrainConfig
from selfnav.selftrain.driving import drive
from selfnav.sim import layouts
from selfnav.sim.branching import BranchingLabeller
from selfnav.sim.compiled import Arena
from selfnav.sim.kinematics import RobotConfig
from selfnav.sim.real_lidar import real_readings
from selfnav.sim.realism import Realism

SELFTRAIN_FORMAT = "selfnav-selftrain/1"
REPORT_FILE = "selftrain.json"
CONFIG_FILE = "_selftrain_config.json"
_MODEL_FILES = ("model.json", "weights.safetensors", "curves.csv")


def chunk_rng(seed: int, round_index: int, world_index: int) -> np.random.Generator:
    """The generator of one round's world: a child of ``SeedSequence(seed)``."""
    sequence = np.random.SeedSequence(seed, spawn_key=(round_index, world_index))
    return np.random.Generator(np.random.PCG64(sequence))


def realism_rng(seed: int, round_index: int, world_index: int) -> np.random.Generator:
    """The generator of one round's world's sensor errors, apart from its walk's."""
    sequence = np.random.SeedSequence(seed, spawn_key=(round_index, world_index, 1))
    return np.random.Generator(np.random.PCG64(sequence))


def label_chunk(
    config: SelfTrainConfig, round_index: int, world_index: int, policy_dir: str | None
) -> tuple[pa.Table, dict[str, Any]]:
    """Drive one world, label every state visited; the records and a few counts."""
    kind, world_seed = config.world_of(round_index, world_index)
    world = layouts.generate(kind, world_seed)
    rng = chunk_rng(config.seed, round_index, world_index)
    rows = int(config.image[0])
    if policy_dir is None:
        visits = drive(
            world,
            None,
            config.states_per_world,
            rng,
            rows=rows,
            downsampling=config.downsampling,
            starts="anywhere",
            max_episode=config.random_episode,
        )
    else:
        from selfnav.controllers.cnn import CNNController

        policy = CNNController(policy_dir).decide_images
        visits = drive(
            world,
            policy,
            config.states_per_world,
            rng,
            rows=rows,
            downsampling=config.downsampling,
            epsilon=config.epsilon,
            starts=config.policy_starts,
        )
    labeller = BranchingLabeller(Arena.build(world), config.horizon, config.safety_horizon)
    labels = labeller.label(visits.poses)
    realism = training_realism(config.realism_of(world_index))
    if realism.active:  # the images a real robot would see; the labels stay exact
        ranges, bearings = real_readings(
            world,
            visits.poses,
            realism,
            realism_rng(config.seed, round_index, world_index),
            RobotConfig().decision_period_s,
            visits.motion,
        )
        visits = replace(visits, ranges=ranges, bearings_deg=bearings)
    taken = visits.decisions.astype(np.intp) - 1
    good = labels.safe[np.arange(len(taken)), taken]
    table = records.decision_table(
        visits.ranges,
        visits.poses,
        visits.bearings_deg,
        visits.decisions,
        good,
        goal_bearing_deg=0.0,
        source="policy",
        world_id=world.world_id,
        seed=config.seed,
        episodes=visits.episodes,
        steps=visits.steps,
        safe=labels.safe,
        progress_m=labels.progress_m,
        horizon=labels.safety_horizon,
    )
    stats = {
        "round": round_index,
        "world": world_index,
        "layout": kind,
        "world_seed": world_seed,
        "world_id": world.world_id,
        "states": len(taken),
        "safe": labels.safe.sum(axis=0).tolist(),
        "no_safe_move": int((~labels.safe.any(axis=1)).sum()),
        "taken_safe": int(good.sum()),
        "collisions": visits.collisions,
        "arrivals": visits.arrivals,
    }
    return table, stats


def training_realism(name: str) -> Realism:
    """Profile ``name`` as training images are read with it: without spurious short
    returns, which the labels (the true world) would teach the network to ignore,
    thin posts with them (BENCHMARKS.md, "Sensor realism in training")."""
    realism = Realism.profile(name)
    return replace(realism, lidar=replace(realism.lidar, spurious_prob=0.0))


def _chunk_job(args: tuple) -> tuple[pa.Table, dict[str, Any], float]:
    """One chunk in a worker: its records, counts and the CPU seconds it took there.

    The policy network comes as its directory, or (a Ray task, maybe on a machine
    without this disk) as its packed files.
    """
    config, round_index, world_index, policy = args
    import numba

    numba.set_num_threads(1)
    cpu = time.process_time()
    if not isinstance(policy, dict):
        table, stats = label_chunk(config, round_index, world_index, policy)
    else:
        with tempfile.TemporaryDirectory(prefix="selfnav-policy-") as policy_dir:
            unpack_directory(policy, policy_dir)
            table, stats = label_chunk(config, round_index, world_index, policy_dir)
    return table, stats, time.process_time() - cpu


def _shard_name(world_index: int) -> str:
    return f"part-{world_index:04d}"


def _map_chunks(
    jobs: list[tuple],
    workers: int,
    backend: str,
    address: str | None,
    done: Callable[[pa.Table, dict, float], None],
) -> None:
    """Run chunk jobs here, in worker processes or on Ray; ``done`` gets each result and
    the CPU seconds its worker spent (0 here: this process's own clock counts it).

    A Ray task gets the policy network's files (it may run on a machine without this disk).
    """
    if backend == "local" and (workers == 1 or len(jobs) <= 1):
        for job in jobs:
            done(*label_chunk(*job), 0.0)
        return
    if backend == "ray":
        jobs = [(*job[:3], None if job[3] is None else pack_directory(job[3])) for job in jobs]
    preload = ["selfnav.selftrain.rounds"]
    with executor(backend, min(workers, len(jobs)), address, preload) as pool:
        futures = {pool.submit(_chunk_job, job) for job in jobs}
        while futures:
            complete, futures = wait(futures, return_when=FIRST_EXCEPTION)
            for future in complete:
                done(*future.result())


def _train_apart(
    data: LabelledSet,
    spec: ModelSpec,
    configs: list[TrainConfig],
    inits: list[dict[str, Any] | None],
    workers: int,
    backend: str,
    address: str | None,
    progress: bool,
) -> tuple[list[TrainResult], float]:
    """An ensemble's members trained in ``workers`` processes or Ray tasks at once,
    member ``i`` in the ``i % workers``-th; the results in member order and the
    workers' CPU seconds.

    A member gets the same weights in any group
    (:func:`selfnav.model.training.train_group`), so ``--workers`` and ``--backend``
    change no result. The bar counts networks as their groups finish.
    """
    from tqdm.auto import tqdm

    n = min(workers, spec.members)
    where = "Ray tasks" if backend == "ray" else "processes"
    parts = [list(range(i, spec.members, n)) for i in range(n)]
    results: dict[int, TrainResult] = {}
    cpu = 0.0
    bar = tqdm(
        total=spec.members,
        desc=f"training {spec.members} networks in {n} {where}",
        unit="network",
        disable=not progress,
    )
    with bar, executor(backend, n, address, preload=["selfnav.selftrain.rounds"]) as pool:
        futures = {
            pool.submit(
                _train_members,
                data,
                spec.network(),
                [configs[i] for i in part],
                [inits[i] for i in part],
            ): part
            for part in parts
        }
        for future in as_completed(futures):
            group, seconds = future.result()
            results.update(zip(futures[future], group, strict=True))
            cpu += seconds
            bar.update(len(group))
    return [results[i] for i in range(spec.members)], cpu


def _train_members(
    data: LabelledSet,
    network: ModelSpec,
    configs: list[TrainConfig],
    inits: list[dict[str, Any] | None],
) -> tuple[list[TrainResult], float]:
    """Some of an ensemble's members, in a worker process: results and CPU seconds."""
    from selfnav.model.training import train_group

    cpu0 = time.process_time()
    group = train_group([data] * len(configs), network, configs, False, inits)
    return group, time.process_time() - cpu0


def _training_set(out: Path, upto: int, config: SelfTrainConfig) -> LabelledSet:
    """All rounds' records up to ``upto``, rendered shard by shard (bounded memory)."""
    parts = []
    rows = int(config.image[0])
    for k in range(upto + 1):
        for _, table in records.iter_shards(out / "data" / f"round-{k:02d}"):
            parts.append(labelled_set(table, rows, config.downsampling, seed=0))
    images = np.concatenate([p.images for p in parts])
    safe = np.concatenate([p.safe for p in parts])
    regret = np.concatenate([p.regret_m for p in parts])
    order = np.random.default_rng(config.seed).permutation(len(safe))
    summary = {
        "kind": "branching",
        "rounds": upto + 1,
        "images": int(len(safe)),
        "safe_share": [round(float(v), 4) for v in safe.mean(axis=0)],
        "no_safe_move": int((~safe.any(axis=1)).sum()),
        "horizon": config.horizon,
    }
    return LabelledSet(images[order], safe[order], regret[order], summary)


def _per_epoch(curves: list[dict]) -> list[dict[str, Any]]:
    """The training curve per epoch: mean training loss/accuracy, validation figures."""
    out = []
    for epoch in sorted({int(c["epoch"]) for c in curves}):
        rows = [c for c in curves if int(c["epoch"]) == epoch]
        val = [c for c in rows if c["val_loss"] is not None]
        out.append(
            {
                "epoch": epoch,
                "train_loss": round(float(np.mean([c["train_loss"] for c in rows])), 6),
                "train_accuracy": round(float(np.mean([c["train_accuracy"] for c in rows])), 6),
                "val_loss": round(float(val[-1]["val_loss"]), 6) if val else None,
                "val_accuracy": round(float(val[-1]["val_accuracy"]), 6) if val else None,
            }
        )
    return out


def _lap(timings: dict[str, float], name: str, wall0: float, cpu0: float, extra: float = 0.0):
    """Wall and CPU seconds of one phase (CPU: this process's since ``cpu0``, plus
    ``extra`` from workers): on a shared machine wall / CPU says how much it waited."""
    timings[f"{name} s"] = round(time.perf_counter() - wall0, 2)
    timings[f"{name} cpu s"] = round(time.process_time() - cpu0 + extra, 2)


def _score(model_dir: Path, config: SelfTrainConfig) -> dict[str, Any]:
    """The round's network on the validation worlds (:data:`VALIDATION_KINDS`), in this
    process: a few thousand decisions each take seconds, less than starting worker
    processes would. Figures are means over every world's runs, so that a round which
    drives the arena as well and the office better wins: the arena alone cannot tell
    rounds apart once each finishes all its traverses there."""
    from selfnav.evaluation.metrics import summarise
    from selfnav.evaluation.protocol import evaluate

    worlds = [layouts.generate(kind, VALIDATION_WORLD_SEED) for kind in VALIDATION_KINDS]
    runs = [
        r.metrics
        for world in worlds
        for r in evaluate(
            str(model_dir), world, seeds=config.eval_seeds, decisions=config.eval_decisions
        ).runs
    ]
    report = summarise(runs)
    keys = ("direction", "north_time", "collision_avoidance", "success_rate", "spl")
    out: dict[str, Any] = {"world_id": worlds[0].world_id, "layouts": list(VALIDATION_KINDS)}
    out.update({k: report[k] for k in keys})
    out.update({k: report[k] for k in ("goal_arrivals", "collisions", "total_decisions")})
    return out


def _score_packed(model: dict[str, bytes], config: SelfTrainConfig) -> dict[str, Any]:
    """:func:`_score` of a network sent as its files (a Ray task on any machine)."""
    with tempfile.TemporaryDirectory(prefix="selfnav-score-") as model_dir:
        return _score(unpack_directory(model, model_dir), config)


def best_round(rounds: list[dict[str, Any]]) -> int:
    """The round whose network ``OUT`` keeps: the best on the validation worlds by success
    plus direction (issue 10's two targets, weighed alike: a robot circling in a dead
    end never collides, so only direction shows it), then collision avoidance; the later
    round on a tie. A round can overfit what the previous network visited; the
    evaluation worlds are never looked at."""

    def score(k: int) -> tuple[float, float, int]:
        e = rounds[k]["evaluation"]
        return (
            (e["success_rate"]["mean"] or 0.0) + (e["direction"]["mean"] or 0.0),
            e["collision_avoidance"]["mean"] or 0.0,
            k,
        )

    return max(range(len(rounds)), key=score)


def _check_or_write_config(out: Path, config: SelfTrainConfig, resume: bool) -> None:
    path = out / CONFIG_FILE
    wanted = json.dumps(config.to_dict(), sort_keys=True, indent=1)
    if path.exists():
        if not resume:
            raise ValueError(f"{out}: already holds a selftrain run; pass --resume to carry on")
        if path.read_text() != wanted:
            raise ValueError(f"{out}: made with another selftrain config; use a new --out")
        return
    if out.exists() and any(out.iterdir()):
        raise ValueError(f"{out}: exists and is not a selftrain run; use a new --out")
    out.mkdir(parents=True, exist_ok=True)
    atomic.write_text(path, wanted)


def selftrain(
    out: str | Path,
    config: SelfTrainConfig,
    workers: int = 1,
    backend: str = "local",
    resume: bool = False,
    progress: bool = False,
    address: str | None = None,
) -> dict[str, Any]:
    """Run (or finish) the rounds into ``out``; returns what ``selftrain.json`` holds.

    ``backend="ray"`` runs every round's driving and labelling (``workers`` tasks at a
    time), training and scoring as Ray tasks on the cluster at ``address``
    (``None``: ``RAY_ADDRESS``, else a local Ray): the same files as ``local``.
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    if address is not None and backend != "ray":
        raise ValueError(f"a Ray address ({address}) needs backend ray, got {backend!r}")
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if backend == "ray":
        import_ray()  # before anything is written
    with ray_connection(address) if backend == "ray" else contextlib.nullcontext():
        return _selftrain(Path(out), config, workers, backend, address, resume, progress)


def _selftrain(
    out: Path,
    config: SelfTrainConfig,
    workers: int,
    backend: str,
    address: str | None,
    resume: bool,
    progress: bool,
) -> dict[str, Any]:
    from tqdm.auto import tqdm

    from selfnav.model.store import load_model, save_model
    from selfnav.model.training import train_group, write_curves_csv

    _check_or_write_config(out, config, resume)
    spec = ModelSpec.from_image_type(
        config.image, heads="multilabel", downsampling=config.downsampling, members=config.ensemble
    )
    timings: dict[str, float] = {}
    rounds: list[dict[str, Any]] = []
    started = time.perf_counter()
    policy: str | None = None
    for k in range(config.rounds):
        round_dir = out / "rounds" / f"round-{k:02d}"
        data_dir = out / "data" / f"round-{k:02d}"
        summary_path = round_dir / "round.json"
        if summary_path.exists():
            rounds.append(json.loads(summary_path.read_text()))
            policy = str(round_dir)
            continue
        t0, c0 = time.perf_counter(), time.process_time()
        data_dir.mkdir(parents=True, exist_ok=True)
        atomic.remove_partial_files(data_dir)
        have = {p.stem for p in records.list_shards(data_dir)}
        todo = [w for w in range(config.worlds_per_round) if _shard_name(w) not in have]
        bar = tqdm(
            total=config.worlds_per_round * config.states_per_world,
            initial=(config.worlds_per_round - len(todo)) * config.states_per_world,
            desc=f"round {k}: driving and labelling",
            unit="state",
            disable=not progress,
            mininterval=0.5,
        )

        worker_cpu = [0.0]

        def done(
            table: pa.Table,
            stats: dict,
            cpu: float,
            data_dir: Path = data_dir,
            bar=bar,
            worker_cpu: list[float] = worker_cpu,
        ) -> None:
            records.write_shard(data_dir, table, _shard_name(stats["world"]), stats=stats)
            worker_cpu[0] += cpu
            bar.update(stats["states"])

        jobs = [(config, k, w, policy) for w in todo]
        _map_chunks(jobs, workers, backend, address, done)
        bar.close()
        chunks = [records.shard_stats(p) for p in records.list_shards(data_dir)]
        _lap(timings, f"round {k} data", t0, c0, worker_cpu[0])
        t0, c0 = time.perf_counter(), time.process_time()
        data = _training_set(out, k, config)
        inits: list[dict[str, Any] | None] = [None] * spec.members
        train_config = config.train
        if policy is not None and config.warm_epochs:
            inits = [*spec.split_members(load_model(policy).tensors)]
            train_config = replace(config.train, epochs=config.warm_epochs)
        configs = [replace(train_config, seed=train_config.seed + i) for i in range(spec.members)]
        training_cpu = 0.0
        if workers > 1 and spec.members > 1:
            group, training_cpu = _train_apart(
                data, spec, configs, inits, workers, backend, address, progress
            )
        else:
            nets = [data] * spec.members
            shown = progress and backend == "local"  # a Ray task's bar would not show
            group = run_once(
                backend, address, train_group, nets, spec.network(), configs, shown, inits
            )
        result = replace(group[0], tensors=spec.join_members([r.tensors for r in group]))
        if spec.members > 1:  # the summary is member 0's; each member's result beside it
            keys = ("final_val_accuracy", "final_val_loss")
            result.summary["members"] = [{key: r.summary[key] for key in keys} for r in group]
        _lap(timings, f"round {k} training", t0, c0, training_cpu)
        if round_dir.exists():
            shutil.rmtree(round_dir)
        meta = {
            "seed": config.seed,
            "decision_rule": config.rule.to_dict(),
            "training": {**result.summary, "set": data.summary},
            "selftrain": {"round": k, "config": config.to_dict()},
        }
        tmp_dir = round_dir.with_name(f".{round_dir.name}.tmp")
        if tmp_dir.exists():
            shutil.rmtree(tmp_dir)
        save_model(tmp_dir, spec, result.tensors, meta)
        write_curves_csv(result.curves, tmp_dir / "curves.csv")
        t0, c0 = time.perf_counter(), time.process_time()
        if backend == "local":
            evaluation = _score(tmp_dir, config)
        else:
            evaluation = run_once(backend, address, _score_packed, pack_directory(tmp_dir), config)
        _lap(timings, f"round {k} evaluation", t0, c0)
        # Timings are in timings.json; how members were grouped depends on --workers.
        unkept = ("seconds", "seconds_per_network", "group_size")
        training = {k2: v for k2, v in result.summary.items() if k2 not in unkept}
        summary = {
            "round": k,
            "policy": "random walk" if policy is None else f"round {k - 1} network",
            "states": int(sum(c["states"] for c in chunks)),
            "training_states": len(data),
            "labels": {
                "safe": [int(sum(c["safe"][m] for c in chunks)) for m in range(3)],
                "no_safe_move": int(sum(c["no_safe_move"] for c in chunks)),
                "taken_safe": int(sum(c["taken_safe"] for c in chunks)),
            },
            "driving": {
                "collisions": int(sum(c["collisions"] for c in chunks)),
                "arrivals": int(sum(c["arrivals"] for c in chunks)),
            },
            "worlds": [
                {key: c[key] for key in ("layout", "world_seed", "world_id", "states")}
                for c in chunks
            ],
            "training": training,
            "curve": _per_epoch(result.curves),
            "evaluation": evaluation,
        }
        atomic.write_json(tmp_dir / "round.json", summary)
        atomic.publish_directory(tmp_dir, round_dir)
        rounds.append(summary)
        policy = str(round_dir)
    assert policy is not None
    best = best_round(rounds)
    chosen = out / "rounds" / f"round-{best:02d}"
    for name in _MODEL_FILES:
        atomic.write_bytes(out / name, (chosen / name).read_bytes())
    report = {
        "format": SELFTRAIN_FORMAT,
        "config": config.to_dict(),
        "rounds": rounds,
        "final_round": best,
        "final": rounds[best]["evaluation"],
    }
    atomic.write_json(out / REPORT_FILE, report)
    timings["total s (this invocation)"] = round(time.perf_counter() - started, 2)
    timings["total cpu s (this invocation)"] = round(
        sum(v for key, v in timings.items() if key.endswith(" cpu s")), 2
    )
    atomic.write_json(out / "timings.json", timings)
    return report
