"""Driving with a deep-RL policy from ``selfnav rl`` (stable-baselines3, loaded lazily)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from selfnav.data.images import scan_to_image
from selfnav.decision import Decision

RL_META = "rl.json"


def is_rl_dir(path: str | Path) -> bool:
    """Whether ``path`` holds a policy written by ``selfnav rl``."""
    return (Path(path) / RL_META).is_file()


class RLController:
    """The greedy action of a PPO or DQN policy on the 2x67 image (scaled to 0..1)."""

    def __init__(self, model: str | Path) -> None:
        path = Path(model)
        meta = json.loads((path / RL_META).read_text())
        try:
            from stable_baselines3 import DQN, PPO
        except ImportError:
            raise ValueError(
                "RL policies need stable-baselines3: pip install 'selfnav[rl]'"
            ) from None
        classes: dict[str, Any] = {"ppo": PPO, "dqn": DQN}
        cls = classes.get(str(meta.get("algo")))
        if cls is None:
            raise ValueError(f"{path / RL_META}: unknown algo {meta.get('algo')!r}")
        self.policy = cls.load(str(path / "policy.zip"), device="cpu")
        self.meta = meta

    def decide(
        self, ranges: NDArray[np.float64], bearing_deg: float, goal_bearing_deg: float = 0.0
    ) -> Decision:
        image = scan_to_image(ranges, bearing_deg, goal_bearing_deg, rows=2)
        action, _ = self.policy.predict((image / 255.0).astype(np.float32), deterministic=True)
        return Decision(int(action) + 1)
