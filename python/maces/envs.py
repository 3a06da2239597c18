"""maces's environments behind Gymnasium's ``Env`` and ``VectorEnv`` interfaces.

Seeding follows Gymnasium's: ``reset(seed=s)`` draws a classic-control env's initial state from
NumPy's ``PCG64(SeedSequence(s))`` exactly as Gymnasium's own env does (the draw is made in Rust
with a bit-exact port of that generator), so ``maces/CartPole-v1`` and Gymnasium's ``CartPole-v1``
give the same trajectory for the same seed and actions.
"""
from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import _maces

# Gymnasium's time limits for the ids it has; Find the Goal ends its own episodes.
# Gymnasium's episode limit of each id, from maces's environment registry (None: none, or
# the env cuts its own episodes).
MAX_EPISODE_STEPS = {k: v for k, v in _maces.env_limits() if v is not None}


def _space(d: dict[str, Any]) -> spaces.Space:
    if d["kind"] == "discrete":
        return spaces.Discrete(d["n"])
    shape = tuple(d["shape"])
    low = np.asarray(d["low"], dtype=np.float32).reshape(shape)
    high = np.asarray(d["high"], dtype=np.float32).reshape(shape)
    return spaces.Box(low=low, high=high, shape=shape, dtype=np.float32)


class MacesEnv(gymnasium.Env):
    """One maces environment as a ``gymnasium.Env`` (no time limit of its own: ``gymnasium.make``
    adds Gymnasium's)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, env_id: str, render_mode: str | None = None):
        self._raw = _maces.RawEnv(env_id, 0)
        self.env_id = env_id
        self.observation_space = _space(self._raw.observation_space())
        self.action_space = _space(self._raw.action_space())
        self._discrete_obs = isinstance(self.observation_space, spaces.Discrete)
        # Every env draws itself (classic control as Gymnasium does, toy text as grids).
        self.metadata = {"render_modes": ["rgb_array"], "render_fps": 10 if env_id == "FindTheGoal" else 30}
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r}: maces environments render as 'rgb_array'")
        self.render_mode = render_mode

    def _obs(self, o: np.ndarray):
        if self._discrete_obs:
            return int(o[0])
        return o.reshape(self.observation_space.shape)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        obs = self._raw.reset(seed)
        return self._obs(obs), self._raw.info()

    def step(self, action):
        obs, reward, terminated, truncated = self._raw.step(action)
        return self._obs(obs), float(reward), bool(terminated), bool(truncated), self._raw.info()

    def render(self):
        if self.render_mode == "rgb_array":
            return self._raw.render_rgb()
        return None

    @property
    def state(self) -> np.ndarray:
        """The internal f64 state of a classic-control env (Gymnasium's ``env.unwrapped.state``)."""
        return np.asarray(self._raw.state())


class MacesVectorEnv(VectorEnv):
    """``num_envs`` maces environments stepped in one native call with the GIL released;
    Gymnasium's next-step autoreset (the step after an episode ends resets that env, with reward 0).
    Its ``info`` is empty: toy text's ``prob`` and Taxi's ``action_mask`` come from the single env."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, env_id: str, num_envs: int = 1, max_episode_steps: int | None = None, **kwargs):
        if kwargs:
            raise ValueError(f"unexpected arguments {sorted(kwargs)}")
        self._raw = _maces.VecEnv(env_id, num_envs, 0, max_episode_steps)
        self.env_id = env_id
        self.num_envs = num_envs
        single = _maces.RawEnv(env_id, 0)
        self.single_observation_space = _space(single.observation_space())
        self.single_action_space = _space(single.action_space())
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._shape = (num_envs,) + tuple(self.single_observation_space.shape or ())
        self._discrete_obs = isinstance(self.single_observation_space, spaces.Discrete)

    def _obs(self, o: np.ndarray):
        if self._discrete_obs:
            return o[:, 0].astype(np.int64)
        return o.reshape(self._shape)

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        if isinstance(seed, (list, tuple)):
            raise ValueError("maces vector envs take one seed (env i is seeded with seed + i)")
        if seed is not None:
            self._np_random, _ = gymnasium.utils.seeding.np_random(seed)
        return self._obs(self._raw.reset(seed)), {}

    def step(self, actions):
        if isinstance(self.single_action_space, spaces.Discrete):
            actions = np.asarray(actions, dtype=np.int64).reshape(self.num_envs)
        else:
            actions = np.asarray(actions, dtype=np.float32).reshape(self.num_envs, -1)
        obs, rewards, terminated, truncated = self._raw.step(actions)
        return self._obs(obs), rewards, terminated, truncated, {}

    def close_extras(self, **kwargs):
        pass


def make_vec(env_id: str, num_envs: int, max_episode_steps: int | None = -1) -> MacesVectorEnv:
    """A vector env of a maces id (``"CartPole-v1"``) with Gymnasium's time limit for it
    (``max_episode_steps=None`` for none)."""
    if max_episode_steps == -1:
        max_episode_steps = MAX_EPISODE_STEPS.get(env_id)
    return MacesVectorEnv(env_id, num_envs, max_episode_steps)


def register_envs() -> None:
    """Registers every maces environment in Gymnasium as ``maces/<id>``."""
    for env_id in _maces.env_ids():
        name = f"maces/{env_id}"
        if name in gymnasium.registry:
            continue
        gymnasium.register(
            id=name,
            entry_point="maces.envs:MacesEnv",
            vector_entry_point="maces.envs:MacesVectorEnv",
            kwargs={"env_id": env_id},
            max_episode_steps=MAX_EPISODE_STEPS.get(env_id),
        )
