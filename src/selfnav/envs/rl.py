"""A deep-RL baseline: stable-baselines3 PPO or DQN on ``selfnav/Arena-v0``.

The agent sees what the paper's CNN sees (the 2x67 image, scaled to 0..1) and is
rewarded with the environment's default: metres gained along the goal bearing,
minus 1 on a collision, plus 10 at the goal end. It trains on a generated arena
that no evaluation uses (seed :data:`~selfnav.selftrain.config.TRAIN_WORLD_SEED`).
The result is a directory with ``policy.zip`` (SB3's own format) and ``rl.json``;
:func:`selfnav.load_controller` drives with it like any other controller.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from selfnav import atomic
from selfnav.selftrain.config import TRAIN_WORLD_SEED

RL_FORMAT = "selfnav-rl/1"
ALGOS = ("ppo", "dqn")


def _algo_class(algo: str):
    try:
        from stable_baselines3 import DQN, PPO
    except ImportError:
        raise ValueError(
            "the RL baseline needs stable-baselines3: pip install 'selfnav[rl]'"
        ) from None
    return {"ppo": PPO, "dqn": DQN}[algo]


def _quiet_logger():
    """A logger with no outputs and no folder: SB3's default makes ``/tmp/SB3-<date>``."""
    from stable_baselines3.common.logger import Logger

    return Logger(folder=None, output_formats=[])


def make_env(world_seed: int = TRAIN_WORLD_SEED, seed: int = 0):
    """The training environment: ``selfnav/Arena-v0`` on a training world, images in 0..1."""
    import gymnasium as gym
    from gymnasium import spaces

    import selfnav.envs  # noqa: F401 - registers the id
    from selfnav.sim import layouts

    env = gym.make("selfnav/Arena-v0", world=layouts.generate("arena", world_seed))
    box = env.observation_space
    scaled = spaces.Box(0.0, 1.0, box.shape, np.float32)
    env = gym.wrappers.TransformObservation(env, lambda o: (o / 255.0).astype(np.float32), scaled)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    return env


def train_rl(
    algo: str, steps: int, out: str | Path, seed: int = 0, world_seed: int = TRAIN_WORLD_SEED
) -> dict[str, Any]:
    """Train ``algo`` for ``steps`` environment steps and write the policy to ``out``."""
    if algo not in ALGOS:
        raise ValueError(f"algo must be one of {', '.join(ALGOS)}, got {algo!r}")
    if steps <= 0:
        raise ValueError(f"steps must be > 0, got {steps}")
    cls = _algo_class(algo)
    import torch

    torch.set_num_threads(1)
    env = make_env(world_seed, seed)
    started, cpu = time.perf_counter(), time.process_time()
    # Rollouts and a replay buffer sized for a laptop: SB3's DQN default buffer (a
    # million observations) would take half a gigabyte.
    kwargs = {"n_steps": 512, "batch_size": 64} if algo == "ppo" else {"buffer_size": 50_000}
    model = cls("MlpPolicy", env, seed=seed, verbose=0, device="cpu", **kwargs)
    model.set_logger(_quiet_logger())
    model.learn(total_timesteps=int(steps))
    seconds = max(time.perf_counter() - started, 1e-9)
    cpu_seconds = time.process_time() - cpu
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    model.save(str(out / "policy.zip"))
    meta = {
        "format": RL_FORMAT,
        "algo": algo,
        "steps": int(steps),
        "seed": int(seed),
        "world_seed": int(world_seed),
        "observation": "image2 / 255",
        "reward": "progress (m along the goal) - 1 per collision + 10 at the goal end",
        "seconds": round(seconds, 2),
        "steps_per_second": round(steps / seconds, 1),
        # On a shared machine wall time is mostly waiting; CPU time is the work done.
        "cpu_seconds": round(cpu_seconds, 2),
    }
    atomic.write_json(out / "rl.json", meta)
    return meta


def rl_task(config: dict[str, Any], inputs: list[Path], out: Path, context: dict) -> dict:
    """``selfnav reproduce``'s step that trains one baseline (a runner task, see
    :mod:`selfnav.reproduce.runner`); the CLI hands it to the report's pipeline, which
    sits below this layer."""
    meta = train_rl(
        str(config["algo"]),
        int(config["steps"]),
        out,
        seed=int(config["seed"]),
        world_seed=int(config["world_seed"]),
    )
    return {"steps": meta["steps"], "seconds": meta["seconds"]}
