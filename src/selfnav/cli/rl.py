"""``selfnav rl``: a deep-RL baseline (stable-baselines3 PPO or DQN) on ``selfnav/Arena-v0``."""

from __future__ import annotations

import argparse
from pathlib import Path

from selfnav.cli.args import positive_int


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "rl",
        help="train a deep-RL baseline (PPO or DQN) on the Gymnasium environment",
        description="Train stable-baselines3 PPO or DQN for --steps environment steps on a "
        "training arena (never an evaluation world); MODEL then works with selfnav evaluate.",
    )
    p.add_argument("--algo", choices=("ppo", "dqn"), required=True, help="algorithm")
    p.add_argument("--steps", type=positive_int, required=True, metavar="N", help="env steps")
    p.add_argument("--out", type=Path, required=True, metavar="MODEL", help="output directory")
    p.add_argument("--seed", type=int, default=0, help="seed (0)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from selfnav.envs.rl import train_rl

    meta = train_rl(args.algo, args.steps, args.out, seed=args.seed)
    print(f"wrote {args.out}: {meta['algo']} after {meta['steps']} steps ({meta['seconds']} s)")
    return 0
