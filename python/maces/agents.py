"""Trained agents from Python: ``maces.load`` reads a file ``maces run --save`` wrote, ``predict``
answers as Stable-Baselines3's does, ``maces.evaluate`` plays Gymnasium episodes with it.
"""
from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np

from . import _maces


def _space(d: dict) -> gymnasium.spaces.Space:
    if d["kind"] == "discrete":
        return gymnasium.spaces.Discrete(int(d["n"]))
    shape = tuple(int(x) for x in d["shape"])
    low = np.asarray(d["low"], dtype=np.float32).reshape(shape)
    high = np.asarray(d["high"], dtype=np.float32).reshape(shape)
    return gymnasium.spaces.Box(low, high, shape=shape, dtype=np.float32)


class Agent:
    """A trained maces agent: ``predict`` for actions, ``q_values`` for a value learner's Q."""

    def __init__(self, native: Any):
        self._native = native
        self.observation_space = _space(native.observation_space)
        self.action_space = _space(native.action_space)
        #: What the file says: env, family, experiment, variant, trial, agent, tag, counters.
        self.info: dict = dict(native.info)

    def _flat(self, obs) -> list[float]:
        return np.asarray(obs, dtype=np.float32).ravel().tolist()

    def _batched(self, observation) -> tuple[bool, list]:
        obs = np.asarray(observation, dtype=np.float32)
        shape = self.observation_space.shape or ()
        if obs.shape == tuple(shape):
            return False, [obs]
        if obs.ndim == len(shape) + 1 and obs.shape[1:] == tuple(shape):
            return True, list(obs)
        raise ValueError(
            f"observation of shape {obs.shape} does not fit the agent's {self.observation_space}")

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """The action for ``observation`` (or a batch of them), as Stable-Baselines3 returns it:
        ``(action, None)``. ``deterministic=False`` takes the learner's exploring action."""
        batch, items = self._batched(observation)
        pick = self._native.greedy if deterministic else self._native.explore
        acts = [pick(self._flat(o)) for o in items]
        if isinstance(self.action_space, gymnasium.spaces.Discrete):
            out = np.asarray(acts, dtype=np.int64)
        else:
            out = np.asarray(acts, dtype=np.float32).reshape((len(acts),) + self.action_space.shape)
        return (out if batch else out[0]), None

    def q_values(self, observation) -> np.ndarray:
        """Q(observation, ·) of a value learner (DQN, tabular, tile coding)."""
        v = self._native.action_values(self._flat(observation))
        if v is None:
            raise ValueError(f"a {self.info['family']} agent keeps no action values")
        return np.asarray(v, dtype=np.float64)


def load(path) -> Agent:
    """Reads a saved agent (``…/agents/<variant>/trial<k>-agent<i>/<tag>.safetensors``)."""
    return Agent(_maces.load_agent(str(path)))


def evaluate(agent: Agent, env: gymnasium.Env, n_episodes: int = 10, seed: int | None = None,
             deterministic: bool = True) -> tuple[float, float]:
    """Plays ``n_episodes`` episodes of ``env`` with ``agent``; returns the mean and the (population)
    standard deviation of their returns. With ``seed``, episode k resets with ``seed + k``."""
    if not isinstance(n_episodes, int) or not 1 <= n_episodes <= 1_000_000:
        raise ValueError(f"n_episodes must be an int from 1 to 1000000, not {n_episodes!r}")
    returns = []
    for k in range(n_episodes):
        obs, _ = env.reset(seed=None if seed is None else seed + k)
        total, done = 0.0, False
        while not done:
            action, _ = agent.predict(obs, deterministic=deterministic)
            obs, reward, terminated, truncated, _ = env.step(action)
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    r = np.asarray(returns)
    return float(r.mean()), float(r.std())
