"""``selfnav selftrain``: a controller that trains itself by branching labels and rounds.

Writes MODEL (a model directory: ``selfnav evaluate MODEL``, ``load_controller``,
``selfnav export MODEL --onnx``), ``MODEL/selftrain.json`` (per round: states,
labels, training curve, evaluation) and ``MODEL/rounds.png``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from selfnav.cli.args import names, positive_int
from selfnav.collection.config import BACKENDS
from selfnav.selftrain.config import PROFILES
from selfnav.sim.realism import PROFILES as REALISM_PROFILES


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "selftrain",
        help="train a controller by itself: branching labels and self-improvement rounds",
        description="Round 0 labels states of a random walk by branching the simulator "
        "(each move safe or not, and its best progress within --horizon moves); each later "
        "round drives the latest network in new generated worlds and labels the states it "
        "visits; a multi-label network is retrained on all of them. Same --seed, same model "
        "and selftrain.json, whatever --workers; --resume finishes an interrupted run.",
    )
    p.add_argument("--out", type=Path, required=True, metavar="MODEL", help="model directory")
    p.add_argument("--profile", choices=tuple(PROFILES), default="quick", help="(quick)")
    p.add_argument("--rounds", type=positive_int, metavar="K", help="rounds (profile's)")
    p.add_argument(
        "--horizon",
        type=positive_int,
        metavar="H",
        help="label horizon (profile's: "
        + ", ".join(f"{name} {c.horizon}" for name, c in PROFILES.items())
        + ")",
    )
    p.add_argument(
        "--safety-horizon",
        type=positive_int,
        metavar="S",
        help="a move is labelled safe only if S more moves can follow it without a collision, "
        "S >= H (profile's: "
        + ", ".join(f"{name} {c.safety_horizon or c.horizon}" for name, c in PROFILES.items())
        + ")",
    )
    p.add_argument(
        "--ensemble",
        type=positive_int,
        metavar="K",
        help="networks trained each round on the same states, their logits averaged "
        "(profile's: " + ", ".join(f"{name} {c.ensemble}" for name, c in PROFILES.items()) + ")",
    )
    p.add_argument(
        "--realism",
        type=names,
        metavar="P1,P2",
        help="sensor realism the training images are read with, world by world in turn "
        f"({', '.join(REALISM_PROFILES)}; the labels stay exact; profile's: none)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed, >= 0 (0)")
    p.add_argument("--workers", type=positive_int, default=1, metavar="K", help="processes (1)")
    p.add_argument(
        "--backend",
        choices=BACKENDS,
        default="local",
        help="where driving, labelling, training and scoring run: local or Ray tasks (local)",
    )
    p.add_argument(
        "--address",
        metavar="HOST:PORT",
        help="Ray cluster to use with --backend ray (default: RAY_ADDRESS, else a local Ray)",
    )
    p.add_argument("--worlds", type=positive_int, metavar="N", help="worlds per round")
    p.add_argument("--states", type=positive_int, metavar="N", help="states per world")
    p.add_argument("--epochs", type=positive_int, metavar="N", help="training epochs")
    p.add_argument("--resume", action="store_true", help="finish the run already in --out")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from selfnav.selftrain.config import profile
    from selfnav.selftrain.rounds import selftrain
    from selfnav.viz.selftrain_plots import plot_rounds

    if args.seed < 0:
        raise ValueError(f"--seed must be >= 0, got {args.seed}")
    config = profile(
        args.profile,
        rounds=args.rounds,
        horizon=args.horizon,
        safety_horizon=args.safety_horizon,
        seed=args.seed,
        worlds_per_round=args.worlds,
        states_per_world=args.states,
        ensemble=args.ensemble,
        realism=args.realism,
    )
    if args.epochs:
        config = replace(config, train=replace(config.train, epochs=args.epochs))
    report = selftrain(
        args.out,
        config,
        workers=args.workers,
        backend=args.backend,
        address=args.address,
        resume=args.resume,
        progress=not args.quiet,
    )
    png = plot_rounds(report, args.out / "rounds.png")
    for r in report["rounds"]:
        e = r["evaluation"]
        success = e["success_rate"]["mean"]
        print(
            f"round {r['round']}: {r['states']} states ({r['training_states']} trained on); "
            f"validation success {100 * (success or 0):.1f} %, direction "
            f"{100 * e['direction']['mean']:.1f} %, collision avoidance "
            f"{100 * e['collision_avoidance']['mean']:.2f} %"
        )
    print(
        f"wrote {args.out} (model: round {report['final_round']}, the best on the validation "
        f"world), {args.out / 'selftrain.json'}, {png}"
    )
    return 0
