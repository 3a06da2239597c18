"""maces's Markov games behind PettingZoo's ``ParallelEnv`` interface.

``maces.parallel_env("Foraging-8x8-2p-2f-v3")`` is Level-Based Foraging as the ``lbforaging``
2.0 package plays it (the native game replays the package's recorded trajectories bit for
bit), stepped in Rust; its agents are ``player_0``, ``player_1``, …. Any PettingZoo parallel
environment, these included, runs in a maces experiment as ``env.id = "pettingzoo:<module>"``
(``<module>.parallel_env()`` builds it) or ``"pettingzoo:maces/<id>"``.
"""
from __future__ import annotations

from typing import Any

from pettingzoo import ParallelEnv

from . import _maces
from .envs import _space


class MacesParallelEnv(ParallelEnv):
    """One of maces's Markov games as a PettingZoo ``ParallelEnv`` (its episodes end all
    agents at once)."""

    metadata = {"name": "maces_parallel_v0", "render_modes": []}

    def __init__(self, game_id: str, seed: int = 0):
        self._raw = _maces.RawGame(game_id, seed)
        self.game_id = game_id
        n = self._raw.agents()
        self.possible_agents = [f"player_{i}" for i in range(n)]
        self.agents: list[str] = []
        self._obs_spaces = {a: _space(self._raw.observation_space(i))
                            for i, a in enumerate(self.possible_agents)}
        self._act_spaces = {a: _space(self._raw.action_space(i))
                            for i, a in enumerate(self.possible_agents)}
        self.render_mode = None

    def observation_space(self, agent: str):
        return self._obs_spaces[agent]

    def action_space(self, agent: str):
        return self._act_spaces[agent]

    def reset(self, seed: int | None = None, options: dict | None = None):
        obs = self._raw.reset(seed)
        self.agents = list(self.possible_agents)
        return dict(zip(self.agents, obs)), {a: {} for a in self.agents}

    def step(self, actions: dict[str, Any]):
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"no action for {', '.join(missing)}")
        obs, rewards, term, trunc = self._raw.step([int(actions[a]) for a in self.possible_agents])
        names = self.possible_agents
        out = (dict(zip(names, obs)), dict(zip(names, rewards)), dict(zip(names, term)),
               dict(zip(names, trunc)), {a: {} for a in names})
        if any(term) or any(trunc):
            self.agents = []
        return out


def parallel_env(game_id: str, seed: int = 0) -> MacesParallelEnv:
    """The maces game ``game_id`` (e.g. ``"Foraging-8x8-2p-2f-coop-v3"``) as a PettingZoo
    parallel environment; ``seed`` seeds it until a reset gives one."""
    return MacesParallelEnv(game_id, seed)
