"""Stable-Baselines3 trains on a maces environment (skipped outside CI when SB3 is missing)."""
import os

import gymnasium as gym
import pytest

import maces  # noqa: F401  (registers maces/…)

try:
    from stable_baselines3 import DQN
except ImportError:  # pragma: no cover
    if os.environ.get("CI", "").lower() in ("true", "1", "yes"):
        raise
    DQN = None


@pytest.mark.skipif(DQN is None, reason="stable-baselines3 is not installed")
def test_sb3_dqn_trains_on_maces_cartpole():
    env = gym.make("maces/CartPole-v1")
    model = DQN("MlpPolicy", env, learning_starts=200, seed=0, device="cpu", verbose=0)
    model.learn(total_timesteps=2000)
    obs, _ = env.reset(seed=1)
    action, _ = model.predict(obs, deterministic=True)
    assert env.action_space.contains(int(action))
