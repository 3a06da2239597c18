"""Stable-Baselines3 on a maces environment learns exactly what it learns on Gymnasium's own
(skipped outside CI when SB3 is missing)."""
import atexit
import os
import shutil
import tempfile

import gymnasium as gym
import pytest

import maces  # noqa: F401  (registers maces/…)

try:
    import torch
    from stable_baselines3 import DQN
except ImportError:  # pragma: no cover
    if os.environ.get("CI", "").lower() in ("true", "1", "yes"):
        raise
    DQN = None

# SB3 makes a log folder in the temp dir ("SB3-<date>") at every learn() even when it logs
# nothing; one folder of our own, removed at exit, takes them all.
_logdir = tempfile.mkdtemp(prefix="maces-sb3-")
atexit.register(shutil.rmtree, _logdir, True)
os.environ["SB3_LOGDIR"] = _logdir


def train_dqn(env_id):
    """SB3's DQN for 2000 steps with seed 0; its initial and trained parameters."""
    env = gym.make(env_id)
    model = DQN("MlpPolicy", env, learning_starts=200, seed=0, device="cpu", verbose=0)
    before = [p.detach().clone() for p in model.policy.parameters()]
    model.learn(total_timesteps=2000)
    after = [p.detach().clone() for p in model.policy.parameters()]
    return before, after


@pytest.mark.skipif(DQN is None, reason="stable-baselines3 is not installed")
def test_sb3_dqn_learns_the_same_on_maces_and_gymnasium_cartpole():
    # The same seed gives the same resets, steps and so the same updates: every parameter of
    # the trained network is equal, bit for bit, and training moved them.
    ours_before, ours = train_dqn("maces/CartPole-v1")
    theirs_before, theirs = train_dqn("CartPole-v1")
    assert len(ours) == len(theirs) > 0
    for k, (a, b) in enumerate(zip(ours_before, theirs_before)):
        assert torch.equal(a, b), f"initial parameter {k}"
    for k, (a, b) in enumerate(zip(ours, theirs)):
        assert torch.equal(a, b), f"trained parameter {k} differs: max |Δ| {float((a - b).abs().max())}"
    assert any(not torch.equal(a, b) for a, b in zip(ours, ours_before)), "training changed nothing"
