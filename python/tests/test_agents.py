"""Trained agents in Python: a saved DQN loads into PyTorch and gives maces's Q-values, predict and
evaluate work on maces's and Gymnasium's own environments, bad files raise ValueError."""
import os

import gymnasium as gym
import numpy as np
import pytest

import maces

try:
    import torch
    from safetensors.torch import load_file
except ImportError:  # pragma: no cover
    if os.environ.get("CI", "").lower() in ("true", "1", "yes"):
        raise
    torch = None

CARTPOLE = """
name = "py-agents"
seed = 4
trials = 1
env = { id = "CartPole-v0" }
goal = { window = 10, bound = 195.0, max_episodes = 400 }
agent = { hidden = [16, 8], lr = 1e-3, gamma = 0.99, batch_size = 32, buffer_size = 5000,
          eps_start = 1.0, eps_final = 0.0, eps_decay_frames = 2000 }
[[variants]]
name = "dqn"
"""

TAXI = """
name = "py-taxi"
seed = 4
trials = 1
algorithm = "q_learning"
env = { id = "Taxi-v4" }
goal = { window = 20, bound = 5.0, max_episodes = 300 }
agent = { alpha = 0.5, gamma = 0.99, eps_start = 1.0, eps_final = 0.05, eps_decay_frames = 20000 }
[[variants]]
name = "q"
"""


def saved(tmp_path, config, name, variant, tag="final"):
    maces.run(config, out=str(tmp_path), save="final,best", quiet=True)
    return tmp_path / name / "agents" / variant / "trial0-agent0" / f"{tag}.safetensors"


@pytest.mark.skipif(torch is None, reason="torch and safetensors are not installed")
def test_saved_dqn_loads_into_torch_with_the_same_q_values(tmp_path):
    path = saved(tmp_path, CARTPOLE, "py-agents", "dqn")
    agent = maces.load(path)
    net = torch.nn.Sequential(torch.nn.Linear(4, 16), torch.nn.ReLU(), torch.nn.Linear(16, 8),
                              torch.nn.ReLU(), torch.nn.Linear(8, 2))
    net.load_state_dict(load_file(str(path)))  # strict: exactly these tensors, these shapes
    rng = np.random.default_rng(0)
    states = rng.uniform(-1.5, 1.5, size=(100, 4)).astype(np.float32)
    with torch.no_grad():
        want = net(torch.from_numpy(states)).numpy().astype(np.float64)
    got = np.stack([agent.q_values(s) for s in states])
    scale = np.abs(want).max()
    assert np.abs(got - want).max() <= 1e-5 * max(1.0, scale)
    actions, _ = agent.predict(states)
    assert (actions == want.argmax(axis=1)).all()


def test_predict_and_evaluate_on_maces_and_gymnasium_envs(tmp_path):
    path = saved(tmp_path, CARTPOLE, "py-agents", "dqn", tag="best")
    agent = maces.load(path)
    assert agent.info["family"] == "dqn" and agent.info["tag"] == "best"
    obs, _ = gym.make("maces/CartPole-v0").reset(seed=0)
    action, state = agent.predict(obs, deterministic=True)
    assert state is None and agent.action_space.contains(int(action))
    for env in (gym.make("maces/CartPole-v0"), gym.make("CartPole-v0")):
        mean, std = maces.evaluate(agent, env, n_episodes=5, seed=10)
        assert mean > 100.0, (env, mean)  # a random policy averages about 22
        assert std >= 0.0
        assert maces.evaluate(agent, env, n_episodes=5, seed=10) == (mean, std)


def test_tabular_agent_plays_taxi(tmp_path):
    path = saved(tmp_path, TAXI, "py-taxi", "q")
    agent = maces.load(path)
    assert agent.q_values(3).shape == (6,)
    action, _ = agent.predict(3)
    assert action == int(np.argmax(agent.q_values(3)))
    with pytest.raises(ValueError, match="not a state"):
        agent.predict(10_000)


def test_bad_files_and_observations_raise_value_error(tmp_path):
    bad = tmp_path / "bad.safetensors"
    bad.write_bytes(b"not an agent at all")
    with pytest.raises(ValueError, match="bad.safetensors"):
        maces.load(bad)
    with pytest.raises(ValueError, match="not a regular file"):
        maces.load(tmp_path)
    path = saved(tmp_path, CARTPOLE, "py-agents", "dqn")
    agent = maces.load(path)
    with pytest.raises(ValueError, match="does not fit"):
        agent.predict(np.zeros(6, dtype=np.float32))
    with pytest.raises(ValueError, match="save needs out"):
        maces.run(CARTPOLE, save="final")
    with pytest.raises(ValueError, match="not a save tag"):
        maces.run(CARTPOLE, out=str(tmp_path / "x"), save="sometimes")


FIND_THE_GOAL = """
name = "py-room"
seed = 6
trials = 1
env = { id = "FindTheGoal", max_episode_steps = 20 }
goal = { window = 2, bound = 1e9, max_episodes = 3 }
agent = { network = "small_cnn", lr = 1e-3, gamma = 0.97, batch_size = 8, buffer_size = 100,
          eps_start = 1.0, eps_final = 0.1, eps_decay_frames = 30 }
[[variants]]
name = "cnn"
"""


@pytest.mark.skipif(torch is None, reason="torch and safetensors are not installed")
def test_saved_cnn_loads_into_torch_conv2d_layers(tmp_path):
    path = saved(tmp_path, FIND_THE_GOAL, "py-room", "cnn")
    agent = maces.load(path)
    n = agent.action_space.n
    nn = torch.nn
    # 84 → (84 − 8)/4 + 1 = 20 → (20 − 4)/2 + 1 = 9: 16·9·9 inputs to the dense layer.
    net = nn.Sequential(nn.Conv2d(4, 8, 8, stride=4), nn.ReLU(), nn.Conv2d(8, 16, 4, stride=2),
                        nn.ReLU(), nn.Flatten(), nn.Linear(16 * 9 * 9, 64), nn.ReLU(),
                        nn.Linear(64, n))
    net.load_state_dict(load_file(str(path)))
    env = gym.make("maces/FindTheGoal")
    obs, _ = env.reset(seed=2)
    states = []
    for _ in range(10):
        states.append(np.asarray(obs, dtype=np.float32))
        obs, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            obs, _ = env.reset()
    with torch.no_grad():
        want = net(torch.from_numpy(np.stack(states))).numpy().astype(np.float64)
    got = np.stack([agent.q_values(s) for s in states])
    assert np.abs(got - want).max() <= 1e-5 * max(1.0, np.abs(want).max())


def test_run_checkpoints_and_leaves_none_behind(tmp_path):
    res = maces.run(CARTPOLE, out=str(tmp_path), checkpoint_every=5, quiet=True)
    assert len(res) == 1
    ckpts = tmp_path / "py-agents" / "checkpoints"
    assert not ckpts.exists() or not any(p.is_file() for p in ckpts.rglob("*")), "deleted once written"
    with pytest.raises(ValueError, match="checkpoint_every needs out"):
        maces.run(CARTPOLE, checkpoint_every=5)
