"""The Gymnasium environment: API contract, vectorisation, seeding, and an RL smoke test."""

import warnings

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium", reason="the gym extra: pip install selfnav[gym]")

from gymnasium.utils.env_checker import check_env

import selfnav.envs
from selfnav import Pose


@pytest.mark.parametrize("observation", ["image2", "image1", "ranges"])
@pytest.mark.parametrize("render_mode", [None, "rgb_array"])
def test_env_passes_the_gymnasium_checker_without_warnings(observation, render_mode):
    env = gym.make(selfnav.envs.ENV_ID, observation=observation, render_mode=render_mode)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)


def test_image_observation_is_the_papers_2x67_image_of_the_scan():
    env = gym.make(selfnav.envs.ENV_ID, observation="image2")
    obs, info = env.reset(seed=0, options={"pose": (10.0, 2.0, np.pi / 2)})
    assert obs.shape == (2, 67) and obs.dtype == np.uint8
    # Facing the goal (north): the compass row is white straight ahead (column 33).
    assert obs[0, 33] == obs[0].max() > 250
    assert info["x"] == pytest.approx(10.0) and info["bearing_deg"] == pytest.approx(0.0)


def test_collision_terminates_with_the_penalty_and_progress_is_rewarded():
    env = gym.make(selfnav.envs.ENV_ID, observation="ranges", collision_penalty=5.0)
    env.reset(seed=0, options={"pose": (10.0, 2.0, np.pi / 2)})
    _, reward, terminated, truncated, info = env.step(0)  # straight north: 0.45 m of progress
    assert reward == pytest.approx(0.45) and not terminated and not truncated
    env.reset(seed=0, options={"pose": (0.5, 50.0, np.pi)})  # facing the west wall, 0.2 m gap
    _, reward, terminated, _, info = env.step(0)
    assert terminated and info["collided"]
    assert reward < -4.5


def test_same_seed_same_episode():
    def run(seed):
        env = gym.make(selfnav.envs.ENV_ID)
        obs, _ = env.reset(seed=seed)
        frames = [obs]
        for a in [0, 1, 2, 0, 0, 1]:
            obs, *_ = env.step(a)
            frames.append(obs)
        return np.stack(frames)

    np.testing.assert_array_equal(run(3), run(3))
    assert not np.array_equal(run(3), run(4))


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_vector_envs_step_in_lock_step(mode):
    envs = gym.make_vec(selfnav.envs.ENV_ID, num_envs=2, vectorization_mode=mode)
    try:
        obs, _ = envs.reset(seed=[1, 2])
        assert obs.shape == (2, 2, 67)
        for _ in range(5):
            obs, reward, *_ = envs.step(np.array([0, 1]))
        assert obs.shape == (2, 2, 67) and reward.shape == (2,)
    finally:
        envs.close()


def test_bad_options_and_actions_are_refused_clearly():
    with pytest.raises(ValueError, match="observation"):
        selfnav.envs.ArenaEnv(observation="pixels")
    env = selfnav.envs.ArenaEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action must be 0"):
        env.step(3)
    with pytest.raises(ValueError, match="not free"):
        env.reset(options={"pose": Pose(0.1, 50.0, 0.0).as_array()})


def test_stable_baselines3_trains_on_the_env():
    sb3 = pytest.importorskip("stable_baselines3", reason="the rl extra")
    torch = pytest.importorskip("torch", reason="the train extra")
    torch.set_num_threads(1)
    env = gym.make(selfnav.envs.ENV_ID, observation="image2", max_episode_steps=50)
    model = sb3.PPO("MlpPolicy", env, n_steps=64, batch_size=32, n_epochs=1, seed=0, verbose=0)
    # SB3's default logger would make /tmp/SB3-<date>; a test leaves nothing behind.
    model.set_logger(sb3.common.logger.Logger(folder=None, output_formats=[]))
    model.learn(total_timesteps=192)
    action, _ = model.predict(env.reset(seed=0)[0], deterministic=True)
    assert env.action_space.contains(int(action))
    assert model.num_timesteps >= 192
