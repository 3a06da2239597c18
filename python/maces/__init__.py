"""maces from Python: its environments as Gymnasium environments (``gymnasium.make("maces/CartPole-v1")``),
a vector env stepped in one native call, experiments (``maces.run``), the K-S test and reports.

Experiments run in Rust with the GIL released; errors arrive as ``ValueError`` (bad input: config,
action, id) or ``RuntimeError`` (a run that failed), with maces's message.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable, Sequence

import gymnasium

from . import _maces
from .agents import Agent, evaluate, load
from .envs import MacesEnv, MacesVectorEnv, make_vec, register_envs

__all__ = ["MacesEnv", "MacesVectorEnv", "make_vec", "run", "Results", "ks_2samp", "report", "env_ids",
           "Agent", "load", "evaluate", "parallel_env"]

register_envs()


def env_ids() -> list[str]:
    """The ids of maces's environments (registered in Gymnasium as ``maces/<id>``)."""
    return list(_maces.env_ids())


@dataclass
class Results:
    """The result lines of a run (one dict per agent of each trial, as the JSONL files hold)."""

    lines: list[dict[str, Any]] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.lines)

    def __iter__(self):
        return iter(self.lines)

    def __getitem__(self, i):
        return self.lines[i]

    def variant(self, name: str) -> "Results":
        """The lines of one variant."""
        return Results([r for r in self.lines if r["variant"] == name])

    def etc(self, variant: str | None = None) -> list[int]:
        """Episodes to convergence, one per agent (of one variant when named)."""
        return [r["etc"] for r in (self.variant(variant) if variant else self)]

    def to_pandas(self):
        """A pandas DataFrame, one row per line (needs pandas)."""
        import pandas as pd

        return pd.DataFrame(self.lines)


def _config_text(config: Any) -> str:
    """A config as the native side reads it: a path or TOML text as given, a dict as JSON."""
    if isinstance(config, dict):
        def plain(x):
            # numpy scalars and arrays (e.g. a swept learning rate) as plain numbers and lists
            if hasattr(x, "tolist"):
                return x.tolist()
            raise TypeError(f"config value {x!r} of type {type(x).__name__} is not a number, "
                            "string, bool, list or dict")
        try:
            return json.dumps(config, default=plain, allow_nan=False)
        except (TypeError, ValueError) as e:
            raise ValueError(f"config dict: {e}") from None
    return str(config)


def run(
    config: str | dict,
    trials: int | None = None,
    variants: str | Sequence[str] | None = None,
    threads: int = 0,
    out: str | None = None,
    resume: bool = False,
    quiet: bool = False,
    save: str | None = None,
    checkpoint_every: int | None = None,
) -> Results:
    """Runs an experiment file (or TOML text, or a dict with the file's keys) as ``maces run``
    does; progress goes to stderr.

    A dict is validated as a file is: ``{"name": "x", "env": {"id": "CartPole-v0"}, "agent":
    {"lr": 1e-3}, "variants": [{"name": "dqn"}]}``; a bad value's error names its key path.

    With ``out`` the result lines are also written to ``<out>/<name>/`` (resumable with
    ``resume=True``); ``threads=0`` uses every core (results do not depend on it). ``save``
    (``"final"``, ``"best"``, ``"every:N"`` or a comma-separated list, needs ``out``) keeps the
    trained agents under ``<out>/<name>/agents/`` for ``maces.load``; ``checkpoint_every=N``
    (needs ``out``) checkpoints each trial every N episodes, and ``resume=True`` continues
    trials from their checkpoints after a crash.
    """
    if isinstance(variants, str):
        variants = [variants]  # one name, not its letters
    lines = _maces.run(_config_text(config), trials, list(variants) if variants else None, threads,
                       None if out is None else str(out), resume, quiet, _bridge_make, save,
                       checkpoint_every, _pettingzoo_make)
    return Results([json.loads(s) for s in lines])


def _space_dict(space: gymnasium.spaces.Space) -> dict:
    """A Gymnasium Discrete or Box space as the dict the native side reads."""
    import numpy as np

    if isinstance(space, gymnasium.spaces.Discrete):
        if int(space.start) != 0:
            raise ValueError(f"Discrete spaces must start at 0, not {space.start}")
        return {"kind": "discrete", "n": int(space.n)}
    if isinstance(space, gymnasium.spaces.Box):
        return {"kind": "box", "low": np.asarray(space.low, dtype=np.float32).ravel().tolist(),
                "high": np.asarray(space.high, dtype=np.float32).ravel().tolist(),
                "shape": [int(d) for d in space.shape]}
    raise ValueError(f"maces runs Gymnasium environments with Discrete or Box spaces, not {space}")


def parallel_env(game_id: str, seed: int = 0):
    """One of maces's Markov games (``"Foraging-8x8-2p-2f-v3"``) as a PettingZoo
    ``ParallelEnv`` (needs the ``pettingzoo`` package)."""
    from .games import parallel_env as make

    return make(game_id, seed)


def _pettingzoo_make(module: str):
    """The bridge's factory for ``env.id = "pettingzoo:<module>"``: ``<module>.parallel_env()``
    (or maces's own game for ``maces/<id>``), its agents' names and their spaces."""
    import importlib

    if module.startswith("maces/"):
        env = parallel_env(module[len("maces/"):])
    else:
        try:
            env = importlib.import_module(module).parallel_env()
        except ImportError as e:
            raise ValueError(f"cannot import {module}: {e}") from None
    names = list(env.possible_agents)
    return (env, names, [_space_dict(env.observation_space(a)) for a in names],
            [_space_dict(env.action_space(a)) for a in names])


def _bridge_make(env_id: str):
    """The bridge's factory for ``env.id = "gymnasium:<id>"``: the env and its two spaces."""
    env = gymnasium.make(env_id)
    return env, _space_dict(env.observation_space), _space_dict(env.action_space)


def ks_2samp(x: Iterable[float], y: Iterable[float], alternative: str = "two-sided",
             method: str = "auto") -> tuple[float, float]:
    """Two-sample Kolmogorov-Smirnov test, as ``scipy.stats.ks_2samp``: (statistic, p-value)."""
    return _maces.ks_2samp([float(v) for v in x], [float(v) for v in y], alternative, method)


def report(results_dir: str) -> str:
    """Writes report.md, report.html and plots/ for a results folder; returns the HTML path."""
    return _maces.report(str(results_dir))
