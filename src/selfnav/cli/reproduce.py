"""``selfnav reproduce``: the paper's experiments in one command, as a report beside its numbers.

Collects (or reuses) the unsupervised and expert data, trains every network of
both experiments (training bias 0..90 % on 2x67 images, output bias x = 0..0.25
on 1x67, each with its supervised benchmark), evaluates them and the reference
controllers over seeds, and writes ``DIR/report.md``, ``DIR/report.html``,
``DIR/results.json``, the Tables A3/A4 CSVs and the figures. ``DIR/cache`` keeps
every finished step: run the same command again to finish an interrupted run,
or with one setting changed to rerun only what depends on it.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from selfnav.cli.args import capped_workers, check_output_dir, positive_int
from selfnav.collection.config import BACKENDS


def register(sub: argparse._SubParsersAction) -> None:
    from selfnav.reproduce.profiles import PROFILES

    p = sub.add_parser(
        "reproduce",
        help="reproduce the paper's experiments and write a report beside its numbers",
        description=(
            "Reproduce both of the paper's experiments (training bias, output bias) with their "
            "supervised benchmarks and reference controllers; writes DIR/report.md, "
            "report.html, results.json, Tables A3/A4 as CSV and Figures 2, 4, 5, 6, A1, A2. "
            "Finished steps are cached in DIR/cache: rerun to resume, or change a setting to "
            "rerun only its dependants."
        ),
    )
    p.add_argument(
        "--profile",
        choices=tuple(PROFILES),
        default="quick",
        help="quick (minutes), paper (the paper's sizes) or smoke (tests); default quick",
    )
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output directory")
    p.add_argument(
        "--workers",
        type=positive_int,
        metavar="K",
        help="processes for collection, training, evaluation (default: up to 2, the CPUs)",
    )
    p.add_argument(
        "--backend",
        choices=BACKENDS,
        default="local",
        help="where collection, training and evaluation steps run: local processes or Ray "
        "tasks, the same results (local)",
    )
    p.add_argument(
        "--address",
        metavar="HOST:PORT",
        help="Ray cluster to use with --backend ray (default: RAY_ADDRESS, else a local Ray)",
    )
    p.add_argument("--seeds", type=positive_int, metavar="R", help="evaluation seeds per setting")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="change one profile field, e.g. --set decisions=500 --set biases=0,30 (repeatable)",
    )
    p.add_argument(
        "--no-beyond",
        action="store_true",
        help="skip the 'Beyond the paper' section (self-training, RL baselines, every layout)",
    )
    p.add_argument("--quiet", action="store_true", help="no per-step lines")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from selfnav.reproduce.profiles import get_profile, parse_setting

    check_output_dir(args.out)
    overrides = dict(parse_setting(s) for s in args.set)
    if args.seeds is not None:
        overrides["seeds"] = args.seeds
    profile = get_profile(args.profile, **overrides)
    workers = (
        capped_workers("reproduce", args.workers)
        if args.workers
        else max(1, min(2, os.cpu_count() or 1))
    )
    from selfnav.reproduce.pipeline import reproduce

    command = "selfnav " + " ".join(sys.argv[1:]) if sys.argv[1:2] == ["reproduce"] else ""
    outcome = reproduce(
        profile,
        args.out,
        workers=workers,
        backend=args.backend,
        address=args.address,
        progress=not args.quiet,
        echo=None if args.quiet else print,
        command=command,
        beyond=not args.no_beyond,
        tasks=_rl_task(),
    )
    # The paper's experiments and the section beyond it are timed apart (issue 13).
    beyond_seconds = 0.0 if outcome.beyond is None else outcome.beyond.seconds
    for f in outcome.results["findings"]:
        print(f"{f['verdict']:>15}: {f['claim']}")
    print(
        f"{len(outcome.stats.ran)} steps ran, {len(outcome.stats.reused)} reused, "
        f"{outcome.seconds - beyond_seconds:.1f} s; report: {outcome.files['markdown']} "
        f"(and {outcome.files['html'].name}, results.json, figures) in {args.out}"
    )
    if outcome.beyond is not None:
        b = outcome.beyond
        print(
            f"beyond the paper: {len(b.ran)} steps ran, {len(b.reused)} reused, "
            f"{b.seconds:.1f} s; {outcome.files['beyond']}"
        )
    return 0


def _rl_task() -> dict:
    """The RL baselines' step, where stable-baselines3 is installed (else no RL rows)."""
    import importlib.util

    if importlib.util.find_spec("stable_baselines3") is None:
        return {}
    from selfnav.envs.rl import rl_task

    return {"rl": rl_task}
