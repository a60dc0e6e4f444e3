"""Gymnasium environments. Importing this package registers ``selfnav/Arena-v0``.

Gymnasium is an optional extra (``pip install selfnav[gym]``); the core never imports it.

    import gymnasium as gym
    import selfnav.envs  # registers the id
    env = gym.make("selfnav/Arena-v0", observation="image2")
"""

from gymnasium.envs.registration import register, registry

from selfnav.envs.arena import ArenaEnv

ENV_ID = "selfnav/Arena-v0"

if ENV_ID not in registry:
    register(id=ENV_ID, entry_point="selfnav.envs.arena:ArenaEnv", max_episode_steps=1000)

__all__ = ["ENV_ID", "ArenaEnv"]
